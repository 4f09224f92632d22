#include "server/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <utility>

#include "core/engine/reacquirer.h"
#include "grpc/health/v1/health.pb.h"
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

}  // namespace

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
      static_cast<double>(limits.frame_cache_bytes) + 450.0 * static_cast<double>(stored_keypoints);
  return static_cast<int64_t>(total);
}

struct ReacqServer::Impl {
  ServerOptions options;
  std::unique_ptr<Reacquirer> engine;
  std::unique_ptr<ReacquisitionService> service;
  std::unique_ptr<grpc::Server> server;
  int port = 0;
  std::string address;

  std::mutex mutex;
  std::condition_variable done_cv;
  bool shutdown_started = false;
  bool shutdown_done = false;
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
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  StatusOr<std::unique_ptr<Reacquirer>> engine = Reacquirer::Create(options.engine, store);
  if (!engine.ok()) return engine.status();
  impl->engine = std::move(*engine);
  impl->service = std::make_unique<ReacquisitionService>(impl->engine.get(), options);

  // Process-wide switches; they apply to servers built after them.
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  // gRPC's health service has no protobuf descriptors of its own: referencing ours links them
  // in, so that reflection can describe grpc.health.v1.Health too.
  static const google::protobuf::FileDescriptor* const health_file =
      grpc::health::v1::HealthCheckRequest::descriptor()->file();
  (void)health_file;

  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen_address, grpc::InsecureServerCredentials(), &impl->port);
  builder.RegisterService(impl->service.get());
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
  spdlog::info("listening: address={} objects={} views={} store={} workers={} queue_depth={}",
               impl->address, impl->engine->num_objects(), impl->engine->num_views(),
               options.store_description, impl->service->num_workers(), options.limits.queue_depth);
  return std::unique_ptr<ReacqServer>(new ReacqServer(std::move(impl)));
}

int ReacqServer::port() const { return impl_->port; }
std::string ReacqServer::address() const { return impl_->address; }
int ReacqServer::num_objects() const { return impl_->engine->num_objects(); }
ServerStats ReacqServer::stats() const { return impl_->service->stats(); }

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
