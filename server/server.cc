#include "server/server.h"

#include <arpa/inet.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/security/tls_certificate_provider.h>
#include <grpcpp/security/tls_credentials_options.h>
#include <grpcpp/support/server_interceptor.h>
#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>
#include <utility>

#include "core/common/rpc_codes.h"
#include "core/engine/reacquirer.h"
#include "core/store/write_behind.h"
#include "core/tracking/backend.h"
#include "grpc/health/v1/health.pb.h"
#include "server/metrics_http.h"
#include "server/server_metrics.h"
#include "server/service.h"

#ifndef REACQ_VERSION
#define REACQ_VERSION "unknown"
#endif

namespace reacq::server {

const char* ServerVersion() { return REACQ_VERSION; }

namespace {

Status CheckRange(const char* name, int64_t value, int64_t low, int64_t high) {
  if (value < low || value > high) {
    return InvalidArgument(std::string("limit ") + name + "=" + std::to_string(value) +
                           " is out of range [" + std::to_string(low) + ", " +
                           std::to_string(high) + "]");
  }
  return Status::Ok();
}

StatusOr<std::string> ReadPem(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return InvalidArgument("cannot read the " + what + " " + path);
  std::ostringstream text;
  text << in.rdbuf();
  if (text.str().find("-----BEGIN ") == std::string::npos) {
    return InvalidArgument("the " + what + " " + path + " is not PEM");
  }
  return text.str();
}

std::string OpenSslError() {
  const unsigned long e = ERR_get_error();
  ERR_clear_error();
  if (e == 0) return "unknown error";
  char buffer[256];
  ERR_error_string_n(e, buffer, sizeof(buffer));
  return buffer;
}

}  // namespace

bool IsLoopbackAddress(const std::string& listen_address) {
  if (listen_address.rfind("unix:", 0) == 0 || listen_address.rfind("unix-abstract:", 0) == 0) {
    return true;
  }
  std::string host;
  if (!listen_address.empty() && listen_address[0] == '[') {
    const size_t close = listen_address.find(']');
    if (close == std::string::npos) return false;
    host = listen_address.substr(1, close - 1);
  } else {
    const size_t colon = listen_address.rfind(':');
    host = listen_address.substr(0, colon);
  }
  if (host == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) {
    return (ntohl(v4.s_addr) >> 24) == 127;
  }
  in6_addr v6{};
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    static const in6_addr loopback = IN6ADDR_LOOPBACK_INIT;
    return std::memcmp(&v6, &loopback, sizeof(v6)) == 0;
  }
  return false;
}

Status TlsOptions::Check() const {
  if (cert_file.empty() && key_file.empty() && client_ca_file.empty()) return Status::Ok();
  if (cert_file.empty() || key_file.empty()) {
    return InvalidArgument("TLS needs both --tls-cert and --tls-key");
  }
  if (reload_interval_s < 1 || reload_interval_s > 86400) {
    return InvalidArgument("tls_reload_interval_s=" + std::to_string(reload_interval_s) +
                           " is out of range [1, 86400]");
  }
  StatusOr<std::string> cert_pem = ReadPem(cert_file, "TLS certificate");
  if (!cert_pem.ok()) return cert_pem.status();
  StatusOr<std::string> key_pem = ReadPem(key_file, "TLS key");
  if (!key_pem.ok()) return key_pem.status();
  if (!client_ca_file.empty()) {
    StatusOr<std::string> ca_pem = ReadPem(client_ca_file, "TLS client CA");
    if (!ca_pem.ok()) return ca_pem.status();
  }
  BIO* cert_bio = BIO_new_mem_buf(cert_pem->data(), static_cast<int>(cert_pem->size()));
  X509* cert = PEM_read_bio_X509(cert_bio, nullptr, nullptr, nullptr);
  BIO_free(cert_bio);
  if (cert == nullptr) {
    return InvalidArgument("the TLS certificate " + cert_file +
                           " cannot be parsed: " + OpenSslError());
  }
  BIO* key_bio = BIO_new_mem_buf(key_pem->data(), static_cast<int>(key_pem->size()));
  EVP_PKEY* key = PEM_read_bio_PrivateKey(key_bio, nullptr, nullptr, nullptr);
  BIO_free(key_bio);
  if (key == nullptr) {
    X509_free(cert);
    return InvalidArgument(
        "the TLS key " + key_file +
        " cannot be parsed (an unencrypted PEM private key is needed): " + OpenSslError());
  }
  const bool match = X509_check_private_key(cert, key) == 1;
  ERR_clear_error();
  EVP_PKEY_free(key);
  X509_free(cert);
  if (!match) {
    return InvalidArgument("the TLS key " + key_file + " does not belong to the certificate " +
                           cert_file);
  }
  return Status::Ok();
}

namespace {
// Plaintext, or TLS from the files of `tls` watched every reload_interval_s (the provider is kept
// in `*certificates` for the server's lifetime).
std::shared_ptr<grpc::ServerCredentials> MakeServerCredentials(
    const TlsOptions& tls,
    std::shared_ptr<grpc::experimental::CertificateProviderInterface>* certificates) {
  if (!tls.enabled()) return grpc::InsecureServerCredentials();
  *certificates = std::make_shared<grpc::experimental::FileWatcherCertificateProvider>(
      tls.key_file, tls.cert_file, tls.client_ca_file,
      static_cast<unsigned>(tls.reload_interval_s));
  grpc::experimental::TlsServerCredentialsOptions tls_options(*certificates);
  tls_options.watch_identity_key_cert_pairs();
  if (!tls.client_ca_file.empty()) {
    tls_options.watch_root_certs();
    tls_options.set_cert_request_type(GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  } else {
    tls_options.set_cert_request_type(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  }
  return grpc::experimental::TlsServerCredentials(tls_options);
}

}  // namespace

Status CheckSecurity(const ServerOptions& options) {
  REACQ_RETURN_IF_ERROR(options.tls.Check());
  if (!options.tls.enabled() && !options.allow_insecure_network &&
      !IsLoopbackAddress(options.listen_address)) {
    return InvalidArgument(
        "refusing to listen on " + options.listen_address +
        " without TLS: that address is reachable from the network, and frames, object names and "
        "tokens would cross it in clear text. Give --tls-cert/--tls-key (scripts/"
        "make-dev-certs.sh makes a test set), listen on 127.0.0.1, or pass "
        "--allow-insecure-network on a network you trust");
  }
  if (options.tokens == nullptr && !options.allow_no_auth &&
      !IsLoopbackAddress(options.listen_address)) {
    return InvalidArgument(
        "refusing to listen on " + options.listen_address +
        " without tokens: anyone who reaches that address could teach, rename and delete "
        "objects. Give --auth-tokens FILE (scripts/make-dev-certs.sh makes one), listen on "
        "127.0.0.1, or pass --allow-no-auth on a network you trust");
  }
  if (!options.metrics_listen.empty()) {
    std::string host;
    int port = 0;
    REACQ_RETURN_IF_ERROR(ParseMetricsListen(options.metrics_listen, &host, &port));
    const std::string address = (host.find(':') != std::string::npos ? "[" + host + "]" : host) +
                                ":" + std::to_string(port);
    if (!options.metrics_allow_network && !IsLoopbackAddress(address)) {
      return InvalidArgument(
          "refusing to serve metrics on " + options.metrics_listen +
          ": the endpoint is plain HTTP without authentication (counts, timings, camera ids). "
          "Listen on 127.0.0.1 (e.g. behind a reverse proxy with TLS and authentication), or pass "
          "--metrics-allow-network on a network you trust");
    }
  }
  return Status::Ok();
}

Status ServerLimits::Check() const {
  REACQ_RETURN_IF_ERROR(CheckRange("max_detect_streams", max_detect_streams, 1, 100000));
  REACQ_RETURN_IF_ERROR(CheckRange("max_watch_streams", max_watch_streams, 0, 100000));
  REACQ_RETURN_IF_ERROR(CheckRange("queue_depth", queue_depth, 1, 1000));
  REACQ_RETURN_IF_ERROR(CheckRange("max_image_width", max_image_width_px, 16, 65535));
  REACQ_RETURN_IF_ERROR(CheckRange("max_image_height", max_image_height_px, 16, 65535));
  REACQ_RETURN_IF_ERROR(CheckRange("max_message_bytes", max_message_bytes, 1024, 2147483647));
  REACQ_RETURN_IF_ERROR(CheckRange("frame_cache_per_camera", frame_cache_per_camera, 0, 10000));
  REACQ_RETURN_IF_ERROR(CheckRange("frame_cache_bytes", frame_cache_bytes, 0, int64_t{1} << 40));
  REACQ_RETURN_IF_ERROR(CheckRange("workers", workers, 0, 1024));
  REACQ_RETURN_IF_ERROR(CheckRange("watch_jpeg_quality", watch_jpeg_quality, 1, 100));
  REACQ_RETURN_IF_ERROR(CheckRange("max_concurrent_teach", max_concurrent_teach, 1, 1024));
  REACQ_RETURN_IF_ERROR(
      CheckRange("max_queued_bytes", max_queued_bytes, 1024 * 1024, int64_t{1} << 40));
  return Status::Ok();
}

int64_t WorstCaseRssBytes(const ServerLimits& limits, const EngineOptions& engine, int workers,
                          int64_t stored_keypoints, int64_t typical_request_bytes) {
  const double w = limits.max_image_width_px, h = limits.max_image_height_px;
  const int side = engine.features.max_working_side_px;
  const double scale = side > 0 && std::max(w, h) > side ? side / std::max(w, h) : 1.0;
  const double working_pixels = w * scale * h * scale;
  const double per_worker = w * h * 5 + kSiftBytesPerWorkingPixel * working_pixels;
  const double request = typical_request_bytes > 0
                             ? std::min<double>(typical_request_bytes, limits.max_message_bytes)
                             : static_cast<double>(limits.max_message_bytes);
  const double total =
      kBaseBytes + workers * per_worker + static_cast<double>(limits.max_queued_bytes) +
      (limits.max_detect_streams + limits.max_concurrent_teach) * request +
      static_cast<double>(limits.frame_cache_bytes) + 450.0 * static_cast<double>(stored_keypoints) +
      // Grown views waiting for their commit, each with the view it replaced (write_behind.h).
      2.0 * static_cast<double>(WriteBehindStore::kDefaultViewCapacity) * 450.0 *
          static_cast<double>(engine.features.max_view_keypoints > 0
                                  ? engine.features.max_view_keypoints
                                  : engine.features.max_features);
  // Tracked frames are at most max_working_side_px on their longer side (a larger frame ends
  // its camera's tracks) and at most W x H.
  const double tracked_pixels =
      side > 0 ? std::min<double>(w, side) * std::min<double>(h, side) : w * h;
  const double frame_bytes_per_pixel =
      static_cast<double>(kTrackBytesPerPixel) +
      static_cast<double>(BackendFor(engine.track.method).FrameBytesPerPixel());
  // Each worker's Detect also builds its own frame's pyramid while the camera keeps its others.
  const double tracks = engine.track.enabled
                            ? (static_cast<double>(engine.track.max_cameras) *
                                   frame_bytes_per_pixel +
                               static_cast<double>(workers) *
                                   (kDetectPyramidBytesPerPixel +
                                    (engine.track.normalise_window_px > 0 ? kNormaliseBytesPerPixel
                                                                          : 0))) *
                                  tracked_pixels
                            : 0.0;
  const int keyframes = engine.augmentation.new_view_static_keyframes;
  const double keypoints_per_frame = engine.features.max_features > 0
                                         ? static_cast<double>(engine.features.max_features)
                                         : tracked_pixels / 4.0;
  const double scene = engine.track.enabled && keyframes > 0
                           ? static_cast<double>(engine.track.max_cameras) * keyframes *
                                 keypoints_per_frame * kKeyframeBytesPerKeypoint
                           : 0.0;
  const double per_track =
      static_cast<double>(kTrackStateBytes) + 24.0 * engine.track.max_points +
      static_cast<double>(kRingPointBytes) * engine.track.ring_max_points +
      static_cast<double>(BackendFor(engine.track.method).BytesPerTrack());
  const double track_state = engine.track.enabled
                                 ? static_cast<double>(engine.track.max_cameras) *
                                       engine.track.max_per_camera * per_track
                                 : 0.0;
  return static_cast<int64_t>(total + tracks + scene + track_state);
}

namespace {

// The engine's store, with every write timed into reacq_store_write_seconds{op}.
class TimedStore final : public ObjectStore {
 public:
  TimedStore(ObjectStore* store, Metrics* metrics) : store_(store), metrics_(metrics) {}

  StatusOr<std::vector<Object>> LoadAll() override { return store_->LoadAll(); }
  StatusOr<std::optional<Object>> LoadObject(int64_t id) override { return store_->LoadObject(id); }
  StatusOr<int64_t> NewObjectId(int64_t proposed) override {
    return Timed("new_object_id", [&] { return store_->NewObjectId(proposed); });
  }
  Status InsertObject(const Object& object) override {
    return Timed("insert_object", [&] { return store_->InsertObject(object); });
  }
  Status InsertView(int64_t object_id, const View& view) override {
    return Timed("insert_view", [&] { return store_->InsertView(object_id, view); });
  }
  Status DeleteView(int64_t object_id, int64_t view_id) override {
    return Timed("delete_view", [&] { return store_->DeleteView(object_id, view_id); });
  }
  Status ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id) override {
    return Timed("replace_view",
                 [&] { return store_->ReplaceView(object_id, view, replaced_view_id); });
  }
  StatusOr<int64_t> NextObjectId() override { return store_->NextObjectId(); }
  Status DeleteObject(int64_t object_id) override {
    return Timed("delete_object", [&] { return store_->DeleteObject(object_id); });
  }
  Status RenameObject(int64_t object_id, const std::string& new_name) override {
    return Timed("rename_object", [&] { return store_->RenameObject(object_id, new_name); });
  }
  Status UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                        const std::optional<WorldEstimate>& world) override {
    return Timed("update_last_seen",
                 [&] { return store_->UpdateLastSeen(object_id, last_seen, world); });
  }
  Status UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                             std::vector<int64_t>* not_found) override {
    return Timed("update_last_seen",
                 [&] { return store_->UpdateLastSeenBatch(updates, not_found); });
  }
  Status SaveCamera(const std::string& camera_id, const CameraCalibration& calibration) override {
    return Timed("save_camera", [&] { return store_->SaveCamera(camera_id, calibration); });
  }
  StatusOr<std::vector<CameraRecord>> LoadCameras() override { return store_->LoadCameras(); }
  bool SharedWithOtherServers() const override { return store_->SharedWithOtherServers(); }

 private:
  static bool Ok(const Status& s) { return s.ok(); }
  template <typename T>
  static bool Ok(const StatusOr<T>& s) {
    return s.ok();
  }
  template <typename Fn>
  auto Timed(const char* op, Fn fn) -> decltype(fn()) {
    const auto t0 = std::chrono::steady_clock::now();
    auto result = fn();
    metrics_->Observe(kStoreWriteSeconds, {{"op", op}},
                      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if (!Ok(result)) metrics_->Add(kStoreErrors, {{"op", op}});
    return result;
  }

  ObjectStore* const store_;
  Metrics* const metrics_;
};

// Counts every finished call by service, method and status code (reacq_rpc_total), and times
// unary ones (reacq_rpc_seconds).
class RpcMetricsInterceptor final : public grpc::experimental::Interceptor {
 public:
  RpcMetricsInterceptor(grpc::experimental::ServerRpcInfo* info, Metrics* metrics)
      : metrics_(metrics),
        unary_(info->type() == grpc::experimental::ServerRpcInfo::Type::UNARY),
        start_(std::chrono::steady_clock::now()) {
    const std::string full = info->method() != nullptr ? info->method() : "";
    const size_t slash = full.rfind('/');
    service_ = slash == std::string::npos
                   ? ""
                   : full.substr(full[0] == '/' ? 1 : 0, slash - (full[0] == '/' ? 1 : 0));
    method_ = slash == std::string::npos ? full : full.substr(slash + 1);
  }

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      metrics_->Add(kRpcTotal, {{"service", service_},
                                {"method", method_},
                                {"code", RpcCodeName(static_cast<int>(status.error_code()))}});
      if (unary_) {
        metrics_->Observe(
            kRpcSeconds, {{"method", method_}},
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
      }
    }
    methods->Proceed();
  }

 private:
  Metrics* const metrics_;
  const bool unary_;
  const std::chrono::steady_clock::time_point start_;
  std::string service_, method_;
};

class RpcMetricsFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit RpcMetricsFactory(Metrics* metrics) : metrics_(metrics) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new RpcMetricsInterceptor(info, metrics_);
  }

 private:
  Metrics* const metrics_;
};

}  // namespace

// Members are destroyed in reverse order: the metrics endpoint first (its scrapes read the
// service and the engine), the metrics last.
struct ReacqServer::Impl {
  ServerOptions options;
  Metrics metrics;
  std::unique_ptr<TimedStore> timed_store;
  std::unique_ptr<WriteBehindStore> write_behind;  // Detect's writes, off the engine's lock
  std::unique_ptr<Reacquirer> engine;
  std::unique_ptr<ReacquisitionService> service;
  std::unique_ptr<grpc::Server> server;
  std::shared_ptr<grpc::experimental::CertificateProviderInterface> certificates;
  int port = 0;
  std::string address;

  std::mutex mutex;
  std::condition_variable done_cv;
  bool shutdown_started = false;
  bool shutdown_done = false;
  std::unique_ptr<MetricsHttpServer> metrics_http;  // --metrics-listen; last: stopped first

  // The queued writes are committed (and their rollbacks made) while the engine is still there.
  ~Impl() {
    if (write_behind) write_behind->Stop();
  }
};

ReacqServer::ReacqServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

ReacqServer::~ReacqServer() {
  Shutdown();
  Wait();
}

StatusOr<std::unique_ptr<ReacqServer>> ReacqServer::Start(const ServerOptions& options,
                                                          ObjectStore* store) {
  REACQ_RETURN_IF_ERROR(options.limits.Check());
  if (options.listen_address.empty()) return InvalidArgument("listen address is empty");
  REACQ_RETURN_IF_ERROR(CheckSecurity(options));
  if (!options.metrics_listen.empty()) {
    std::string host;
    int metrics_port = 0;
    REACQ_RETURN_IF_ERROR(ParseMetricsListen(options.metrics_listen, &host, &metrics_port));
  }
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  DeclareServerMetrics(&impl->metrics);
  if (store != nullptr) {
    impl->timed_store = std::make_unique<TimedStore>(store, &impl->metrics);
    store = impl->timed_store.get();
    if (options.write_behind) {
      impl->write_behind = std::make_unique<WriteBehindStore>(impl->timed_store.get());
      store = impl->write_behind.get();
    }
  }
  StatusOr<std::unique_ptr<Reacquirer>> engine = Reacquirer::Create(options.engine, store);
  if (!engine.ok()) return engine.status();
  impl->engine = std::move(*engine);
  if (impl->write_behind) {
    WriteBehindStore* const writes = impl->write_behind.get();
    writes->SetRollback([engine = impl->engine.get(), stored = impl->timed_store.get()](
                            int64_t object_id, int64_t view_id,
                            const std::optional<View>& restore) {
      // The database is the authority: the object as stored now replaces the model's (in a
      // fleet, another server may have taken the view's id or the last place under the cap,
      // and its changes were applied around the queued view). By hand only when it cannot be
      // read.
      StatusOr<std::optional<Object>> now = stored->LoadObject(object_id);
      if (now.ok()) {
        spdlog::warn("store: object {}: view {} not saved; the object is reloaded as stored",
                     object_id, view_id);
        if (*now) {
          engine->ApplyExternalObject(std::move(**now));
        } else {
          engine->ApplyExternalDelete(object_id);
        }
        return;
      }
      const Status s = restore ? engine->ApplyExternalView(object_id, *restore, view_id)
                               : engine->ApplyExternalRemoveView(object_id, view_id);
      if (s.ok()) {
        spdlog::warn("store: object {}: view {} taken back from the model (not saved){}",
                     object_id, view_id,
                     restore ? ", view " + std::to_string(restore->id) + " restored" : "");
      }
    });
    // Counters from the writer's totals: each scrape adds what happened since the last one.
    auto last = std::make_shared<WriteBehindStore::Stats>();
    impl->metrics.AddCollector([writes, last](Metrics& m) {
      const WriteBehindStore::Stats now = writes->stats();
      m.Set(kStoreQueuedWrites, {{"kind", "view"}}, static_cast<double>(now.queued_views));
      m.Set(kStoreQueuedWrites, {{"kind", "last_seen"}},
            static_cast<double>(now.queued_sightings));
      m.Add(kStoreWritesDropped, {{"kind", "view"}},
            static_cast<double>(now.dropped_views - last->dropped_views));
      m.Add(kStoreBatches, {}, static_cast<double>(now.batches - last->batches));
      *last = now;
    });
  }
  impl->service = std::make_unique<ReacquisitionService>(
      impl->engine.get(), options, &impl->metrics,
      /*shared_store=*/store != nullptr && store->SharedWithOtherServers());

  // Process-wide switches; they apply to servers built after them.
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  // gRPC's health service has no protobuf descriptors of its own: referencing ours links them
  // in, so that reflection can describe grpc.health.v1.Health too.
  static const google::protobuf::FileDescriptor* const health_file =
      grpc::health::v1::HealthCheckRequest::descriptor()->file();
  (void)health_file;

  const std::shared_ptr<grpc::ServerCredentials> credentials =
      MakeServerCredentials(options.tls, &impl->certificates);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen_address, credentials, &impl->port);
  builder.RegisterService(impl->service.get());
  {
    std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> creators;
    creators.push_back(std::make_unique<RpcMetricsFactory>(&impl->metrics));
    builder.experimental().SetInterceptorCreators(std::move(creators));
  }
  builder.SetMaxReceiveMessageSize(static_cast<int>(options.limits.max_message_bytes));
  // Find dead peers (a robot that drove out of Wi-Fi) so that their streams end and free their
  // slots: ping after 60 s of silence, give up 20 s later.
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 60 * 1000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 20 * 1000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10 * 1000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  impl->server = builder.BuildAndStart();
  if (impl->server == nullptr || impl->port == 0) {
    if (impl->server) impl->server->Shutdown();
    impl->service->FinishShutdown();
    return Unavailable("cannot listen on " + options.listen_address +
                       " (address in use, or not a valid host:port?)");
  }
  const size_t colon = options.listen_address.rfind(':');
  impl->address = options.listen_address.substr(0, colon) + ":" + std::to_string(impl->port);
  if (grpc::HealthCheckServiceInterface* health = impl->server->GetHealthCheckService()) {
    health->SetServingStatus(true);
    health->SetServingStatus(v1::Reacquisition::service_full_name(), true);
  }
  std::string security = "plaintext";
  if (options.tls.enabled()) {
    security = options.tls.client_ca_file.empty() ? "tls" : "mutual-tls";
    security += " (files checked every " + std::to_string(options.tls.reload_interval_s) + " s)";
  }
  const std::string auth =
      options.tokens == nullptr
          ? std::string("none")
          : "tokens (" + std::to_string(options.tokens->count(Scope::kAdmin)) + " admin, " +
                std::to_string(options.tokens->count(Scope::kDetect)) + " detect)";
  spdlog::info(
      "listening: address={} security={} auth={} objects={} views={} store={} workers={} "
      "queue_depth={}",
      impl->address, security, auth, impl->engine->num_objects(), impl->engine->num_views(),
      options.store_description, impl->service->num_workers(), options.limits.queue_depth);
  if (!options.tls.enabled() && !IsLoopbackAddress(options.listen_address)) {
    spdlog::warn("serving {} without TLS (--allow-insecure-network)", impl->address);
  }
  if (!options.metrics_listen.empty()) {
    Metrics* metrics = &impl->metrics;
    StatusOr<std::unique_ptr<MetricsHttpServer>> http =
        MetricsHttpServer::Start(options.metrics_listen, [metrics] { return metrics->Render(); });
    if (!http.ok()) {
      impl->server->Shutdown();
      impl->service->FinishShutdown();
      return http.status();
    }
    impl->metrics_http = std::move(*http);
    spdlog::info("metrics: serving {} (Prometheus text format)", impl->metrics_http->url());
  }
  if (options.tokens == nullptr && !IsLoopbackAddress(options.listen_address)) {
    spdlog::warn(
        "serving {} without --auth-tokens: anyone who reaches it can teach, rename "
        "and delete objects",
        impl->address);
  }
  return std::unique_ptr<ReacqServer>(new ReacqServer(std::move(impl)));
}

int ReacqServer::port() const { return impl_->port; }
std::string ReacqServer::address() const { return impl_->address; }
int ReacqServer::num_objects() const { return impl_->engine->num_objects(); }
ServerStats ReacqServer::stats() const { return impl_->service->stats(); }
std::string ReacqServer::RenderMetrics() const { return impl_->metrics.Render(); }
int ReacqServer::metrics_port() const {
  return impl_->metrics_http ? impl_->metrics_http->port() : 0;
}
Reacquirer* ReacqServer::engine() const { return impl_->engine.get(); }

struct StartingUpServer::Impl {
  std::shared_ptr<grpc::experimental::CertificateProviderInterface> certificates;
  std::unique_ptr<grpc::Server> server;
};

StartingUpServer::StartingUpServer(std::unique_ptr<Impl> impl, int port)
    : impl_(std::move(impl)), port_(port) {}

StartingUpServer::~StartingUpServer() {
  impl_->server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
  impl_->server->Wait();
}

StatusOr<std::unique_ptr<StartingUpServer>> StartingUpServer::Start(const std::string& address,
                                                                    const TlsOptions& tls) {
  grpc::EnableDefaultHealthCheckService(true);
  auto impl = std::make_unique<Impl>();
  int port = 0;
  grpc::ServerBuilder builder;
  builder.AddListeningPort(address, MakeServerCredentials(tls, &impl->certificates), &port);
  impl->server = builder.BuildAndStart();
  if (impl->server == nullptr || port == 0) {
    if (impl->server) impl->server->Shutdown();
    return Unavailable("cannot listen on " + address);
  }
  if (grpc::HealthCheckServiceInterface* health = impl->server->GetHealthCheckService()) {
    health->SetServingStatus(false);
    health->SetServingStatus(v1::Reacquisition::service_full_name(), false);
  }
  return std::unique_ptr<StartingUpServer>(new StartingUpServer(std::move(impl), port));
}

Status ReacqServer::ReplaceTokens(std::shared_ptr<const TokenTable> tokens) {
  if (tokens == nullptr) return InvalidArgument("no token table: authentication stays on");
  spdlog::info("tokens replaced: {} admin, {} detect", tokens->count(Scope::kAdmin),
               tokens->count(Scope::kDetect));
  impl_->service->SetTokens(std::move(tokens));
  return Status::Ok();
}

void ReacqServer::Shutdown() {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    if (impl_->shutdown_started) return;
    impl_->shutdown_started = true;
  }
  spdlog::info("shutting down: grace_s={}", impl_->options.shutdown_grace_s);
  if (grpc::HealthCheckServiceInterface* health = impl_->server->GetHealthCheckService()) {
    health->SetServingStatus(false);
  }
  impl_->service->BeginShutdown();
  const auto deadline =
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(impl_->options.shutdown_grace_s * 1000));
  impl_->server->Shutdown(deadline);
  impl_->service->FinishShutdown();
  impl_->server->Wait();
  spdlog::info("stopped");
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->shutdown_done = true;
  }
  impl_->done_cv.notify_all();
}

void ReacqServer::Wait() {
  std::unique_lock<std::mutex> lock(impl_->mutex);
  impl_->done_cv.wait(lock, [this] { return impl_->shutdown_done; });
}

}  // namespace reacq::server
