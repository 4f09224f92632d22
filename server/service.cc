#include "server/service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <future>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <utility>
#include <vector>

#include "server/auth.h"
#include "server/convert.h"
#include "server/frame_cache.h"
#include "server/server_metrics.h"
#include "server/status_mapping.h"
#include "server/worker_pool.h"

namespace reacq::server {
namespace {

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// A processed frame as the Watch streams of its camera see it.
struct Published {
  v1::DetectResponse result;
  std::string jpeg;  // empty when no watcher wants the image
};

class WatchReactor;
std::string ForLog(const std::string& text);

// Who watches which camera. Publish and CloseAll call into reactors with the hub's lock held;
// a reactor removes itself (OnDone) under the same lock, so it cannot disappear meanwhile.
// gRPC never runs a reaction inline from StartWrite/Finish (application reactors are not
// inlineable), so holding the lock across those calls cannot deadlock.
class WatchHub {
 public:
  struct Interest {
    bool any = false;
    bool image = false;
  };
  void Add(const std::string& camera_id, WatchReactor* reactor);
  void Remove(const std::string& camera_id, WatchReactor* reactor);
  Interest InterestIn(const std::string& camera_id) const;
  void Publish(const std::string& camera_id, const std::shared_ptr<const Published>& published);
  void CloseAll();

 private:
  mutable std::mutex mutex_;
  std::multimap<std::string, WatchReactor*> watchers_;
};

}  // namespace

// Everything the handlers and reactors share.
struct ServiceState {
  ServiceState(Reacquirer* engine_in, const ServerOptions& options_in, Metrics* metrics_in)
      : engine(engine_in),
        options(options_in),
        metrics(metrics_in),
        frame_limits{options_in.limits.max_image_width_px, options_in.limits.max_image_height_px},
        cache(options_in.limits.frame_cache_per_camera, options_in.limits.frame_cache_bytes),
        pool(options_in.limits.workers),
        started_ns(NowNs()),
        tokens(options_in.tokens) {}

  // Decodes, validates and detects one frame; fills everything of `out` but the drop counts.
  Status ProcessFrame(const v1::Frame& proto, int64_t receive_ns, uint64_t stream_id,
                      v1::DetectResponse* out);

  // Stream bookkeeping: false (with the status to finish with) when the stream is refused.
  bool AdmitStream(bool detect, grpc::Status* refusal);
  void StreamDone(bool detect);
  // OK when the call may run `method` (its name in reacq.v1.Reacquisition): always when no
  // token file is set; else UNAUTHENTICATED / PERMISSION_DENIED (server/auth.h).
  grpc::Status Authorize(const grpc::ServerContextBase& context, const char* method) const;
  template <typename Fn>
  void UpdateStats(Fn fn) {
    std::lock_guard<std::mutex> lock(stats_mutex);
    fn(stats);
  }

  Reacquirer* const engine;
  const ServerOptions options;
  Metrics* const metrics;  // the server's (server/metrics_series.h names the series)
  const FrameLimits frame_limits;
  FrameCache cache;
  WorkerPool pool;
  WatchHub hub;
  const int64_t started_ns;
  // The token table (nullptr = no authentication); replaced whole by SetTokens (SIGHUP), read
  // with std::atomic_load.
  std::shared_ptr<const TokenTable> tokens;
  std::atomic<uint64_t> next_frame_id{1};
  std::atomic<int64_t> queued_bytes{0};   // all Detect streams' waiting frames, request bytes
  std::atomic<int64_t> queued_frames{0};  // all Detect streams' waiting frames
  std::atomic<int> teaching{0};           // Teach calls admitted (running or waiting)
  std::atomic<uint64_t> next_stream_id{1};

  mutable std::mutex stats_mutex;
  std::condition_variable streams_done;
  bool shutting_down = false;  // guarded by stats_mutex
  ServerStats stats;           // guarded by stats_mutex
};

namespace {

// A stream refused before it started.
template <typename Reactor>
class RefusedReactor final : public Reactor {
 public:
  explicit RefusedReactor(const grpc::Status& status) { this->Finish(status); }
  void OnDone() override { delete this; }
};

// ---------------------------------------------------------------------------------------------
// Detect: frames in, one response per processed frame out.
//
// Bounded everywhere: at most queue_depth frames wait (the oldest is dropped beyond that and
// counted), one frame is being processed, and at most two responses exist (one being written,
// one ready). Processing the next frame waits while a response is ready but unwritten, so a
// client that reads slowly sees its frames dropped, never the server's memory grow.
//
// Threading: reactions (OnReadDone, OnWriteDone, OnCancel) run on gRPC threads, Process on the
// pool. All state is under mutex_; the decisions taken under it (post a task, start a write,
// finish) are carried out after unlocking. Finish is decided exactly once, only when no task
// is pending and no write is in flight, and is always the last thing its caller does with
// `this` (OnDone may delete it right after).
class DetectReactor final : public grpc::ServerBidiReactor<v1::DetectRequest, v1::DetectResponse> {
 public:
  DetectReactor(ServiceState* state, grpc::CallbackServerContext* context)
      : state_(state), context_(context), id_(state->next_stream_id++), peer_(context->peer()) {
    spdlog::info("detect stream opened: stream={} peer={} queue_depth={}", id_, peer_,
                 state_->options.limits.queue_depth);
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    Actions actions;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!ok) {
        reads_done_ = true;  // the client half-closed, or the call ended
        // A deadline or a cancellation also ends the reads, maybe before OnCancel runs.
        if (context_->IsCancelled()) CancelLocked();
      } else if (!finish_decided_ && !cancelled_ && error_.ok()) {
        const int64_t bytes = static_cast<int64_t>(request_.frame().ByteSizeLong());
        const int64_t budget = state_->options.limits.max_queued_bytes;
        // Drop the oldest waiting frame, never the stream: over the queue depth, or while all
        // streams' waiting frames together would exceed max_queued_bytes.
        while (!queue_.empty() &&
               (static_cast<int>(queue_.size()) >= state_->options.limits.queue_depth ||
                state_->queued_bytes.load() + bytes > budget)) {
          const std::string camera = CameraLabel(queue_.front().frame.camera_id());
          PopFrontLocked();
          CountDropLocked(camera);
        }
        ++received_;
        const std::string camera = CameraLabel(request_.frame().camera_id());
        state_->metrics->Add(kFramesReceived, {{"camera", camera}});
        if (state_->queued_bytes.load() + bytes > budget) {
          CountDropLocked(camera);  // other streams hold the budget: this frame is the one dropped
        } else {
          state_->queued_bytes += bytes;
          ++state_->queued_frames;
          queue_.push_back(Pending{std::move(*request_.mutable_frame()), NowNs(), bytes});
        }
        request_.Clear();
        const int queued = static_cast<int>(queue_.size());
        state_->UpdateStats([queued](ServerStats& s) {
          ++s.frames_received;
          s.max_queued_frames_per_stream = std::max(s.max_queued_frames_per_stream, queued);
        });
        // Keep reading: frames that arrive while one is processed wait in the bounded queue.
        // Started under the lock so that it always precedes a Finish decided meanwhile (gRPC
        // never runs a reaction inline from StartRead, so this cannot re-enter).
        StartRead(&request_);
      }
      actions = DecideLocked();
    }
    Run(actions);
  }

  void OnWriteDone(bool ok) override {
    Actions actions;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      write_in_flight_ = false;
      if (!ok) CancelLocked();  // the stream is broken: nothing more can be written
      actions = DecideLocked();
    }
    Run(actions);
  }

  void OnCancel() override {
    Actions actions;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      CancelLocked();
      actions = DecideLocked();
    }
    Run(actions);
  }

  void OnDone() override {
    spdlog::info(
        "detect stream closed: stream={} peer={} status={} frames={} processed={} dropped={}{}",
        id_, peer_, final_code_, received_, processed_, dropped_total_,
        final_message_.empty() ? "" : " error=\"" + final_message_ + "\"");
    state_->StreamDone(/*detect=*/true);
    delete this;
  }

 private:
  struct Pending {
    v1::Frame frame;
    int64_t receive_ns = 0;
    int64_t bytes = 0;  // counted in state_->queued_bytes while queued
  };

  void PopFrontLocked() {
    state_->queued_bytes -= queue_.front().bytes;
    --state_->queued_frames;
    queue_.pop_front();
  }
  void ClearQueueLocked() {
    while (!queue_.empty()) PopFrontLocked();
  }
  void CountDropLocked(const std::string& camera) {
    ++dropped_since_response_;
    ++dropped_total_;
    state_->UpdateStats([](ServerStats& s) { ++s.frames_dropped; });
    state_->metrics->Add(kFramesDropped, {{"camera", camera}});
  }
  struct Actions {
    bool post = false;
    bool write = false;
    std::optional<grpc::Status> finish;
  };

  void CancelLocked() {
    cancelled_ = true;
    ClearQueueLocked();
    ready_.reset();
  }

  Actions DecideLocked() {
    Actions a;
    if (finish_decided_) return a;
    if (!write_in_flight_ && ready_ && !cancelled_) {
      writing_ = std::move(*ready_);
      ready_.reset();
      write_in_flight_ = true;
      a.write = true;
    }
    if (!scheduled_ && !cancelled_ && error_.ok() && !queue_.empty() && !ready_) {
      scheduled_ = true;
      a.post = true;
    }
    const bool idle = !scheduled_ && !write_in_flight_;
    if (idle && (cancelled_ || (!ready_ && (!error_.ok() || (reads_done_ && queue_.empty()))))) {
      finish_decided_ = true;
      grpc::Status status;
      if (cancelled_) {
        status = grpc::Status(grpc::StatusCode::CANCELLED, "the stream was cancelled");
        final_code_ = "CANCELLED";
      } else {
        status = ToGrpcStatus(error_);
        final_code_ = StatusCodeName(error_.code());
        final_message_ = error_.message();
      }
      a.finish = status;
    }
    return a;
  }

  void Run(const Actions& a) {
    if (a.post) state_->pool.Post([this] { Process(); });
    if (a.write) StartWrite(&writing_);
    if (a.finish) Finish(*a.finish);  // last: `this` may be deleted from here on
  }

  // On the pool: one frame, then yield (the next frame is a new task, behind other streams').
  void Process() {
    Pending pending;
    bool have_frame = false;
    Actions actions;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (cancelled_ || queue_.empty()) {
        scheduled_ = false;
        actions = DecideLocked();  // nothing to process; e.g. finish
      } else {
        pending = std::move(queue_.front());
        PopFrontLocked();
        have_frame = true;
      }
    }
    if (!have_frame) {
      Run(actions);
      return;
    }
    v1::DetectResponse response;
    bool failed = false;
    const auto t0 = std::chrono::steady_clock::now();
    Status status = CatchFaults("frame", [&] {
      return state_->ProcessFrame(pending.frame, pending.receive_ns, id_, &response);
    });
    {
      const std::string camera = CameraLabel(pending.frame.camera_id());
      const bool ok = status.ok();
      state_->metrics->Add(ok ? kFramesProcessed : kFramesFailed, {{"camera", camera}});
      state_->metrics->Observe(kDetectProcessing, {}, MsSince(t0) / 1000.0);
      // Arrival at the server to the response being ready to write: queueing included.
      state_->metrics->Observe(kDetectLatency, {}, (NowNs() - pending.receive_ns) * 1e-9);
    }
    if (status.code() == StatusCode::kResourceExhausted || status.code() == StatusCode::kInternal) {
      // The server's failure, not the frame's: this frame is answered with the error and the
      // stream goes on.
      spdlog::warn("frame failed: stream={} sequence={} error=\"{}\"", id_,
                   pending.frame.sequence(), ForLog(status.ToString()));
      response.Clear();
      response.set_camera_id(pending.frame.camera_id().empty() ? kDefaultCameraId
                                                               : pending.frame.camera_id());
      response.set_sequence(pending.frame.sequence());
      response.set_timestamp_ns(pending.frame.timestamp_ns());
      response.set_error_code(static_cast<int32_t>(ToGrpcCode(status.code())));
      response.set_error_message(status.message());
      failed = true;
      status = Status::Ok();
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      scheduled_ = false;
      if (!status.ok()) {
        error_ = status;
        ClearQueueLocked();
      } else if (!cancelled_) {
        ++processed_;
        response.set_frames_dropped(dropped_since_response_);
        response.set_frames_dropped_total(dropped_total_);
        dropped_since_response_ = 0;
        const bool waits = write_in_flight_;
        ready_ = std::move(response);
        const int buffered = 1 + (write_in_flight_ ? 1 : 0);
        state_->UpdateStats([waits, buffered, failed](ServerStats& s) {
          ++(failed ? s.frames_failed : s.frames_processed);
          if (waits) ++s.write_waits;
          s.max_buffered_responses_per_stream =
              std::max(s.max_buffered_responses_per_stream, buffered);
        });
      }
      actions = DecideLocked();
    }
    Run(actions);
  }

  ServiceState* const state_;
  grpc::CallbackServerContext* const context_;  // valid until OnDone
  const uint64_t id_;
  const std::string peer_;
  v1::DetectRequest request_;   // owned by gRPC between StartRead and OnReadDone
  v1::DetectResponse writing_;  // owned by gRPC between StartWrite and OnWriteDone

  std::mutex mutex_;
  std::deque<Pending> queue_;
  std::optional<v1::DetectResponse> ready_;
  bool scheduled_ = false;  // a Process task is posted or running
  bool write_in_flight_ = false;
  bool reads_done_ = false;
  bool cancelled_ = false;
  bool finish_decided_ = false;
  Status error_;
  uint64_t dropped_since_response_ = 0;
  uint64_t dropped_total_ = 0;
  uint64_t received_ = 0;
  uint64_t processed_ = 0;
  std::string final_code_ = "OK";
  std::string final_message_;
};

// ---------------------------------------------------------------------------------------------
// Watch: the latest processed frame of a camera, latest wins.
class WatchReactor final : public grpc::ServerWriteReactor<v1::WatchResponse> {
 public:
  WatchReactor(ServiceState* state, grpc::CallbackServerContext* context, std::string camera_id,
               bool omit_image)
      : state_(state),
        id_(state->next_stream_id++),
        peer_(context->peer()),
        camera_id_(std::move(camera_id)),
        omit_image_(omit_image) {
    spdlog::info("watch stream opened: stream={} peer={} camera={} image={}", id_, peer_,
                 camera_id_, !omit_image_);
    state_->hub.Add(camera_id_, this);
  }

  bool wants_image() const { return !omit_image_; }

  // From the hub (its lock held).
  void Offer(const std::shared_ptr<const Published>& published) {
    bool write = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (finish_decided_ || cancelled_ || closing_) return;
      if (write_in_flight_) {
        if (latest_) ++skipped_;  // replaced before it was sent
        latest_ = published;
        return;
      }
      ComposeLocked(*published);
      write = true;
    }
    if (write) StartWrite(&writing_);
  }

  // From the hub at shutdown (its lock held).
  void Close() {
    std::optional<grpc::Status> finish;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      closing_ = true;
      latest_.reset();
      finish = MaybeFinishLocked();
    }
    if (finish) Finish(*finish);
  }

  void OnWriteDone(bool ok) override {
    bool write = false;
    std::optional<grpc::Status> finish;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      write_in_flight_ = false;
      if (!ok) cancelled_ = true;
      if (!cancelled_ && !closing_ && latest_) {
        const std::shared_ptr<const Published> next = std::move(latest_);
        latest_.reset();
        ComposeLocked(*next);
        write = true;
      } else {
        finish = MaybeFinishLocked();
      }
    }
    if (write) StartWrite(&writing_);
    if (finish) Finish(*finish);
  }

  void OnCancel() override {
    std::optional<grpc::Status> finish;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      cancelled_ = true;
      latest_.reset();
      finish = MaybeFinishLocked();
    }
    if (finish) Finish(*finish);
  }

  void OnDone() override {
    state_->hub.Remove(camera_id_, this);
    spdlog::info("watch stream closed: stream={} peer={} camera={} sent={} skipped={}", id_, peer_,
                 camera_id_, sent_, skipped_total_);
    state_->StreamDone(/*detect=*/false);
    delete this;
  }

 private:
  void ComposeLocked(const Published& published) {
    writing_.Clear();
    *writing_.mutable_result() = published.result;
    if (!omit_image_) writing_.set_jpeg(published.jpeg);
    writing_.set_results_skipped(skipped_);
    skipped_total_ += skipped_;
    skipped_ = 0;
    ++sent_;
    write_in_flight_ = true;
  }

  std::optional<grpc::Status> MaybeFinishLocked() {
    if (finish_decided_ || write_in_flight_ || !(cancelled_ || closing_)) return std::nullopt;
    finish_decided_ = true;
    if (cancelled_) return grpc::Status(grpc::StatusCode::CANCELLED, "the stream was cancelled");
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
  }

  ServiceState* const state_;
  const uint64_t id_;
  const std::string peer_;
  const std::string camera_id_;
  const bool omit_image_;
  v1::WatchResponse writing_;

  std::mutex mutex_;
  std::shared_ptr<const Published> latest_;
  bool write_in_flight_ = false;
  bool cancelled_ = false;
  bool closing_ = false;
  bool finish_decided_ = false;
  uint64_t skipped_ = 0;
  uint64_t skipped_total_ = 0;
  uint64_t sent_ = 0;
};

void WatchHub::Add(const std::string& camera_id, WatchReactor* reactor) {
  std::lock_guard<std::mutex> lock(mutex_);
  watchers_.emplace(camera_id, reactor);
}

void WatchHub::Remove(const std::string& camera_id, WatchReactor* reactor) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto [begin, end] = watchers_.equal_range(camera_id);
  for (auto it = begin; it != end; ++it) {
    if (it->second == reactor) {
      watchers_.erase(it);
      return;
    }
  }
}

WatchHub::Interest WatchHub::InterestIn(const std::string& camera_id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  Interest interest;
  auto [begin, end] = watchers_.equal_range(camera_id);
  for (auto it = begin; it != end; ++it) {
    interest.any = true;
    interest.image = interest.image || it->second->wants_image();
  }
  return interest;
}

void WatchHub::Publish(const std::string& camera_id,
                       const std::shared_ptr<const Published>& published) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto [begin, end] = watchers_.equal_range(camera_id);
  for (auto it = begin; it != end; ++it) it->second->Offer(published);
}

void WatchHub::CloseAll() {
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& [camera, reactor] : watchers_) reactor->Close();
}

std::string EncodeJpeg(const cv::Mat& image, int quality) {
  std::vector<uchar> buffer;
  try {
    if (!cv::imencode(".jpg", image, buffer, {cv::IMWRITE_JPEG_QUALITY, quality})) return {};
  } catch (const cv::Exception& e) {
    spdlog::warn("watch: cannot encode the frame as JPEG: {}", e.what());
    return {};
  }
  return std::string(buffer.begin(), buffer.end());
}

// A client's string as it may appear in a log line: control characters (a refused name may
// hold some) become '?', and it is cut at 80 bytes.
std::string ForLog(const std::string& text) {
  std::string out = text.substr(0, 80);
  for (char& c : out) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f || c == '"') c = '?';
  }
  return text.size() > 80 ? out + "..." : out;
}

Status FrameContext(const Status& status, const v1::Frame& frame) {
  if (frame.sequence() == 0) return status;
  return Status(status.code(),
                "frame sequence " + std::to_string(frame.sequence()) + ": " + status.message());
}

}  // namespace

Status ServiceState::ProcessFrame(const v1::Frame& proto, int64_t receive_ns, uint64_t stream_id,
                                  v1::DetectResponse* out) {
  const auto t0 = std::chrono::steady_clock::now();
  StatusOr<Frame> frame = FrameFromProto(proto, frame_limits, receive_ns);
  if (!frame.ok()) return FrameContext(frame.status(), proto);
  if (options.fault_hook) options.fault_hook("frame");
  StatusOr<DetectResult> result = engine->Detect(*frame);
  if (!result.ok()) return FrameContext(result.status(), proto);
  const uint64_t frame_id = next_frame_id++;
  auto shared = std::make_shared<const Frame>(std::move(*frame));
  cache.Put(frame_id, proto.sequence(), shared);

  out->set_frame_id(frame_id);
  out->set_camera_id(shared->camera_id);
  out->set_sequence(proto.sequence());
  out->set_timestamp_ns(shared->timestamp_ns);
  for (const Detection& d : result->detections) DetectionToProto(d, out->add_detections());
  for (const ViewAdded& added : result->views_added) {
    std::string name;
    for (const Detection& d : result->detections) {
      if (d.object_id == added.object_id) name = d.name;
    }
    ViewAddedToProto(added, name, out->add_views_added());
    spdlog::info(
        "view added: object={} name=\"{}\" view={} replaced={} scale_to_teach={:.3f} camera={} "
        "frame_id={} stream={}",
        added.object_id, name, added.view_id, added.replaced_view_id, added.scale_to_teach,
        shared->camera_id, frame_id, stream_id);
  }
  out->set_image_width(shared->image.cols);
  out->set_image_height(shared->image.rows);
  out->set_num_frame_features(result->num_frame_features);
  out->set_processing_ms(MsSince(t0));
  if (spdlog::should_log(spdlog::level::debug)) {
    std::string names;
    for (const Detection& d : result->detections) {
      names += fmt::format("{}{}:{:.3f}", names.empty() ? "" : ",", d.name, d.confidence);
    }
    spdlog::debug(
        "frame: stream={} camera={} frame_id={} sequence={} size={}x{} features={} "
        "detections={} [{}] views_added={} extract_ms={:.1f} match_ms={:.1f} total_ms={:.1f}",
        stream_id, shared->camera_id, frame_id, proto.sequence(), shared->image.cols,
        shared->image.rows, result->num_frame_features, result->detections.size(), names,
        result->views_added.size(), result->extract_ms, result->match_ms, out->processing_ms());
  }

  const WatchHub::Interest interest = hub.InterestIn(shared->camera_id);
  if (interest.any) {
    auto published = std::make_shared<Published>();
    published->result = *out;
    if (interest.image)
      published->jpeg = EncodeJpeg(shared->image, options.limits.watch_jpeg_quality);
    hub.Publish(shared->camera_id, published);
  }
  return Status::Ok();
}

bool ServiceState::AdmitStream(bool detect, grpc::Status* refusal) {
  std::lock_guard<std::mutex> lock(stats_mutex);
  if (shutting_down) {
    *refusal = grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
    return false;
  }
  int& active = detect ? stats.active_detect_streams : stats.active_watch_streams;
  const int limit = detect ? options.limits.max_detect_streams : options.limits.max_watch_streams;
  if (active >= limit) {
    ++stats.streams_refused;
    *refusal = grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                            std::string("too many concurrent ") + (detect ? "Detect" : "Watch") +
                                " streams: " + std::to_string(active) + " open, the limit is " +
                                std::to_string(limit) +
                                (detect ? " (--max-detect-streams)" : " (--max-watch-streams)"));
    return false;
  }
  ++active;
  return true;
}

grpc::Status ServiceState::Authorize(const grpc::ServerContextBase& context,
                                     const char* method) const {
  const std::shared_ptr<const TokenTable> table = std::atomic_load(&tokens);
  if (table == nullptr) return grpc::Status::OK;
  const std::string full_method =
      std::string("/") + v1::Reacquisition::service_full_name() + "/" + method;
  const Scope required = RequiredScope(full_method);
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  const bool present = it != metadata.end();
  const std::string_view value =
      present ? std::string_view(it->second.data(), it->second.size()) : std::string_view();
  switch (table->Check(present, value, required)) {
    case TokenTable::Outcome::kAllowed:
      return grpc::Status::OK;
    case TokenTable::Outcome::kUnauthenticated:
      spdlog::warn("unauthenticated call refused: method={} peer={} token={}", method,
                   context.peer(), present ? "not valid" : "none");
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          std::string(method) + " needs a valid token: send 'authorization: " +
                              "Bearer TOKEN' (clients: --token-file FILE or REACQ_TOKEN)");
    case TokenTable::Outcome::kPermissionDenied:
      spdlog::warn("call refused for its scope: method={} needs={} peer={}", method,
                   ScopeName(required), context.peer());
      return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                          std::string(method) + " needs a token of scope '" + ScopeName(required) +
                              "'; this token does not have it");
  }
  return grpc::Status(grpc::StatusCode::INTERNAL, "authorization");
}

void ServiceState::StreamDone(bool detect) {
  std::lock_guard<std::mutex> lock(stats_mutex);
  --(detect ? stats.active_detect_streams : stats.active_watch_streams);
  streams_done.notify_all();
}

// ---------------------------------------------------------------------------------------------

ReacquisitionService::ReacquisitionService(Reacquirer* engine, const ServerOptions& options,
                                           Metrics* metrics)
    : state_(std::make_unique<ServiceState>(engine, options, metrics)) {
  metrics->AddCollector([state = state_.get()](Metrics& m) {
    const ServerStats s = [state] {
      std::lock_guard<std::mutex> lock(state->stats_mutex);
      return state->stats;
    }();
    m.Set("reacq_active_streams", {{"kind", "detect"}}, s.active_detect_streams);
    m.Set("reacq_active_streams", {{"kind", "watch"}}, s.active_watch_streams);
    m.Set("reacq_queued_frames", {}, static_cast<double>(state->queued_frames.load()));
    m.Set("reacq_queued_bytes", {}, static_cast<double>(state->queued_bytes.load()));
    m.Set("reacq_objects", {}, state->engine->num_objects());
    m.Set("reacq_views", {}, state->engine->num_views());
    const int64_t keypoints = state->engine->num_keypoints();
    m.Set("reacq_index_keypoints", {}, static_cast<double>(keypoints));
    m.Set("reacq_memory_bound_bytes", {},
          static_cast<double>(WorstCaseRssBytes(state->options.limits, state->engine->options(),
                                                state->pool.num_threads(), keypoints)));
    m.Set("process_resident_memory_bytes", {}, ProcessResidentBytes());
    m.Set("reacq_build_info", {{"version", ServerVersion()}}, 1);
  });
}

ReacquisitionService::~ReacquisitionService() { FinishShutdown(); }

void ReacquisitionService::BeginShutdown() {
  {
    std::lock_guard<std::mutex> lock(state_->stats_mutex);
    state_->shutting_down = true;
  }
  state_->hub.CloseAll();
}

void ReacquisitionService::FinishShutdown() {
  {
    std::unique_lock<std::mutex> lock(state_->stats_mutex);
    state_->shutting_down = true;
    state_->streams_done.wait(lock, [this] {
      return state_->stats.active_detect_streams == 0 && state_->stats.active_watch_streams == 0;
    });
  }
  state_->pool.Stop();
}

ServerStats ReacquisitionService::stats() const {
  std::lock_guard<std::mutex> lock(state_->stats_mutex);
  return state_->stats;
}

void ReacquisitionService::SetTokens(std::shared_ptr<const TokenTable> tokens) {
  std::atomic_store(&state_->tokens, std::move(tokens));
}

int ReacquisitionService::num_workers() const { return state_->pool.num_threads(); }

grpc::ServerBidiReactor<v1::DetectRequest, v1::DetectResponse>* ReacquisitionService::Detect(
    grpc::CallbackServerContext* context) {
  grpc::Status refusal = state_->Authorize(*context, "Detect");
  if (!refusal.ok()) {
    return new RefusedReactor<grpc::ServerBidiReactor<v1::DetectRequest, v1::DetectResponse>>(
        refusal);
  }
  if (!state_->AdmitStream(/*detect=*/true, &refusal)) {
    spdlog::warn("detect stream refused: peer={} reason=\"{}\"", context->peer(),
                 refusal.error_message());
    return new RefusedReactor<grpc::ServerBidiReactor<v1::DetectRequest, v1::DetectResponse>>(
        refusal);
  }
  return new DetectReactor(state_.get(), context);
}

grpc::ServerWriteReactor<v1::WatchResponse>* ReacquisitionService::Watch(
    grpc::CallbackServerContext* context, const v1::WatchRequest* request) {
  const grpc::Status denied = state_->Authorize(*context, "Watch");
  if (!denied.ok()) return new RefusedReactor<grpc::ServerWriteReactor<v1::WatchResponse>>(denied);
  StatusOr<std::string> camera = CameraIdFromProto(request->camera_id(), "camera_id");
  if (!camera.ok()) {
    return new RefusedReactor<grpc::ServerWriteReactor<v1::WatchResponse>>(
        ToGrpcStatus(camera.status()));
  }
  grpc::Status refusal;
  if (!state_->AdmitStream(/*detect=*/false, &refusal)) {
    spdlog::warn("watch stream refused: peer={} reason=\"{}\"", context->peer(),
                 refusal.error_message());
    return new RefusedReactor<grpc::ServerWriteReactor<v1::WatchResponse>>(refusal);
  }
  return new WatchReactor(state_.get(), context, *camera, request->omit_image());
}

grpc::Status ReacquisitionService::Teach(grpc::ServerContext* context,
                                         const v1::TeachRequest* request,
                                         v1::TeachResponse* response) {
  if (grpc::Status denied = state_->Authorize(*context, "Teach"); !denied.ok()) return denied;
  const auto t0 = std::chrono::steady_clock::now();
  auto teach = [&]() -> Status {
    REACQ_RETURN_IF_ERROR(ValidateName(request->name(), "name"));
    std::shared_ptr<const Frame> frame;
    switch (request->source_case()) {
      case v1::TeachRequest::kFrame: {
        StatusOr<Frame> decoded = FrameFromProto(request->frame(), state_->frame_limits, NowNs());
        if (!decoded.ok()) return decoded.status();
        frame = std::make_shared<const Frame>(std::move(*decoded));
        break;
      }
      case v1::TeachRequest::kFrameRef: {
        const v1::FrameRef& ref = request->frame_ref();
        StatusOr<std::string> camera = CameraIdFromProto(ref.camera_id(), "frame_ref.camera_id");
        if (!camera.ok()) return camera.status();
        FrameSelector selector;
        switch (ref.selector_case()) {
          case v1::FrameRef::kFrameId:
            selector = {FrameSelector::Kind::kFrameId, static_cast<int64_t>(ref.frame_id())};
            break;
          case v1::FrameRef::kSequence:
            selector = {FrameSelector::Kind::kSequence, static_cast<int64_t>(ref.sequence())};
            break;
          case v1::FrameRef::kTimestampNs:
            selector = {FrameSelector::Kind::kTimestamp, ref.timestamp_ns()};
            break;
          case v1::FrameRef::SELECTOR_NOT_SET:
            break;
        }
        StatusOr<std::shared_ptr<const Frame>> found = state_->cache.Find(*camera, selector);
        if (!found.ok()) return NotFound("frame_ref: " + found.status().message());
        frame = *found;
        break;
      }
      case v1::TeachRequest::SOURCE_NOT_SET:
        return InvalidArgument("the request has no frame: set frame (an image) or frame_ref");
    }
    StatusOr<Polygon> gesture = PolygonFromProto(request->gesture(), "gesture");
    if (!gesture.ok()) return gesture.status();
    REACQ_RETURN_IF_ERROR(ValidateGestureOnFrame(*gesture, *frame));
    TeachOptions teach_options;
    teach_options.add_view_to_existing = request->add_view_to_existing();
    if (state_->options.fault_hook) state_->options.fault_hook("teach");
    StatusOr<TeachResult> result =
        state_->engine->Teach(*frame, *gesture, request->name(), teach_options);
    if (!result.ok()) return result.status();
    response->set_view_id(result->view_id);
    response->set_num_keypoints(result->num_keypoints);
    StatusOr<Object> object = state_->engine->GetObject(result->object_id);
    if (object.ok()) {
      ObjectToProto(*object, response->mutable_object(),
                    state_->engine->options().min_model_keypoints);
    } else {  // removed meanwhile by another client: report what was taught
      response->mutable_object()->set_id(result->object_id);
      response->mutable_object()->set_name(result->name);
      response->mutable_object()->set_num_views(result->num_views);
    }
    spdlog::info(
        "teach: object={} name=\"{}\" view={} keypoints={} views={} camera={} source={} "
        "size={}x{} add_view={} peer={} ms={:.1f}",
        result->object_id, result->name, result->view_id, result->num_keypoints, result->num_views,
        frame->camera_id,
        request->source_case() == v1::TeachRequest::kFrame ? "frame" : "frame_ref",
        frame->image.cols, frame->image.rows, request->add_view_to_existing(), context->peer(),
        MsSince(t0));
    return Status::Ok();
  };
  Status status;
  const int limit = state_->options.limits.max_concurrent_teach;
  const int admitted = state_->teaching.fetch_add(1);
  if (admitted >= limit) {
    status = ResourceExhausted("too many concurrent Teach calls: " + std::to_string(admitted) +
                               " running or waiting, the limit is " + std::to_string(limit) +
                               " (--max-concurrent-teach); retry shortly");
  } else {
    // On the worker pool, so that frames and teaches together run at most `workers` SIFT
    // extractions at once; this gRPC thread waits for it.
    std::promise<Status> done;
    std::future<Status> result = done.get_future();
    state_->pool.Post([&] { done.set_value(CatchFaults("teach", teach)); });
    status = result.get();
  }
  --state_->teaching;
  if (!status.ok()) {
    spdlog::warn("teach refused: name=\"{}\" peer={} error=\"{}\"", ForLog(request->name()),
                 context->peer(), ForLog(status.ToString()));
  }
  return ToGrpcStatus(status);
}

grpc::Status ReacquisitionService::QueryByName(grpc::ServerContext* context,
                                               const v1::QueryByNameRequest* request,
                                               v1::ObjectInfo* response) {
  if (grpc::Status denied = state_->Authorize(*context, "QueryByName"); !denied.ok()) return denied;
  Status valid = ValidateName(request->name(), "name");
  if (!valid.ok()) return ToGrpcStatus(valid);
  StatusOr<ObjectSummary> summary = state_->engine->QueryByName(request->name());
  if (!summary.ok()) return ToGrpcStatus(summary.status());
  StatusOr<Object> object = state_->engine->GetObject(summary->id);
  if (object.ok()) {
    ObjectToProto(*object, response, state_->engine->options().min_model_keypoints);
  } else {
    SummaryToProto(*summary, response);
  }
  return grpc::Status::OK;
}

grpc::Status ReacquisitionService::ListObjects(grpc::ServerContext* context,
                                               const v1::ListObjectsRequest* /*request*/,
                                               v1::ListObjectsResponse* response) {
  if (grpc::Status denied = state_->Authorize(*context, "ListObjects"); !denied.ok()) return denied;
  for (const ObjectSummary& s : state_->engine->ListObjects()) {
    SummaryToProto(s, response->add_objects());
  }
  return grpc::Status::OK;
}

namespace {

Status CheckId(int64_t id, const std::string& field) {
  if (id <= 0) {
    return InvalidArgument(field + " is " + std::to_string(id) + (id == 0 ? " (missing)" : "") +
                           "; object ids are positive");
  }
  return Status::Ok();
}

}  // namespace

grpc::Status ReacquisitionService::GetObject(grpc::ServerContext* context,
                                             const v1::GetObjectRequest* request,
                                             v1::ObjectInfo* response) {
  if (grpc::Status denied = state_->Authorize(*context, "GetObject"); !denied.ok()) return denied;
  Status valid = CheckId(request->id(), "id");
  if (!valid.ok()) return ToGrpcStatus(valid);
  StatusOr<Object> object = state_->engine->GetObject(request->id());
  if (!object.ok()) return ToGrpcStatus(object.status());
  ObjectToProto(*object, response, state_->engine->options().min_model_keypoints);
  return grpc::Status::OK;
}

grpc::Status ReacquisitionService::RenameObject(grpc::ServerContext* context,
                                                const v1::RenameObjectRequest* request,
                                                v1::ObjectInfo* response) {
  if (grpc::Status denied = state_->Authorize(*context, "RenameObject"); !denied.ok())
    return denied;
  Status status = CheckId(request->id(), "id");
  if (status.ok()) status = ValidateName(request->new_name(), "new_name");
  if (status.ok()) status = state_->engine->RenameObject(request->id(), request->new_name());
  if (!status.ok()) return ToGrpcStatus(status);
  StatusOr<Object> object = state_->engine->GetObject(request->id());
  if (object.ok()) ObjectToProto(*object, response, state_->engine->options().min_model_keypoints);
  spdlog::info("rename: object={} new_name=\"{}\" peer={}", request->id(),
               ForLog(request->new_name()), context->peer());
  return grpc::Status::OK;
}

grpc::Status ReacquisitionService::DeleteObject(grpc::ServerContext* context,
                                                const v1::DeleteObjectRequest* request,
                                                v1::DeleteObjectResponse* response) {
  if (grpc::Status denied = state_->Authorize(*context, "DeleteObject"); !denied.ok())
    return denied;
  Status valid = CheckId(request->id(), "id");
  if (!valid.ok()) return ToGrpcStatus(valid);
  StatusOr<ObjectSummary> summary = state_->engine->GetSummary(request->id());
  if (!summary.ok()) return ToGrpcStatus(summary.status());
  Status removed = state_->engine->RemoveObject(request->id());
  if (!removed.ok()) return ToGrpcStatus(removed);
  SummaryToProto(*summary, response->mutable_object());
  spdlog::info("delete: object={} name=\"{}\" peer={}", summary->id, summary->name,
               context->peer());
  return grpc::Status::OK;
}

grpc::Status ReacquisitionService::RegisterCamera(grpc::ServerContext* context,
                                                  const v1::RegisterCameraRequest* request,
                                                  v1::RegisterCameraResponse* /*response*/) {
  if (grpc::Status denied = state_->Authorize(*context, "RegisterCamera"); !denied.ok())
    return denied;
  auto run = [&]() -> Status {
    StatusOr<std::string> camera = CameraIdFromProto(request->camera_id(), "camera_id");
    if (!camera.ok()) return camera.status();
    if (!request->has_calibration()) return InvalidArgument("calibration is missing");
    StatusOr<CameraCalibration> calibration =
        CalibrationFromProto(request->calibration(), "calibration");
    if (!calibration.ok()) return calibration.status();
    REACQ_RETURN_IF_ERROR(state_->engine->RegisterCamera(*camera, *calibration));
    spdlog::info("camera registered: camera={} fx={} fy={} cx={} cy={} peer={}", *camera,
                 calibration->fx, calibration->fy, calibration->cx, calibration->cy,
                 context->peer());
    return Status::Ok();
  };
  return ToGrpcStatus(run());
}

grpc::Status ReacquisitionService::GetServerInfo(grpc::ServerContext* context,
                                                 const v1::GetServerInfoRequest* /*request*/,
                                                 v1::ServerInfo* response) {
  if (grpc::Status denied = state_->Authorize(*context, "GetServerInfo"); !denied.ok())
    return denied;
  response->set_version(ServerVersion());
  response->set_api("reacq.v1");
  const EngineOptions& engine_options = state_->engine->options();
  for (const OptionInfo& info : DescribeOptions()) {
    v1::EngineParameter* p = response->add_engine_parameters();
    p->set_name(info.name);
    StatusOr<std::string> value = GetOption(engine_options, info.name);
    p->set_value(value.ok() ? *value : "");
    p->set_default_value(info.default_value);
    p->set_description(info.description);
  }
  response->set_num_objects(state_->engine->num_objects());
  response->set_num_views(state_->engine->num_views());
  response->set_store(state_->options.store_description);
  const ServerLimits& l = state_->options.limits;
  v1::ServerLimits* limits = response->mutable_limits();
  limits->set_max_detect_streams(l.max_detect_streams);
  limits->set_max_watch_streams(l.max_watch_streams);
  limits->set_queue_depth(l.queue_depth);
  limits->set_max_image_width(l.max_image_width_px);
  limits->set_max_image_height(l.max_image_height_px);
  limits->set_max_message_bytes(l.max_message_bytes);
  limits->set_frame_cache_per_camera(l.frame_cache_per_camera);
  limits->set_workers(state_->pool.num_threads());
  limits->set_max_concurrent_teach(l.max_concurrent_teach);
  limits->set_max_queued_bytes(l.max_queued_bytes);
  limits->set_frame_cache_bytes(l.frame_cache_bytes);
  limits->set_max_working_side_px(engine_options.features.max_working_side_px);
  limits->set_max_frame_keypoints(engine_options.features.max_features);
  limits->set_max_view_keypoints(engine_options.features.max_view_keypoints);
  limits->set_memory_bound_bytes(WorstCaseRssBytes(l, engine_options, state_->pool.num_threads(),
                                                   state_->engine->num_keypoints()));
  const ServerStats s = stats();
  response->set_active_detect_streams(s.active_detect_streams);
  response->set_active_watch_streams(s.active_watch_streams);
  response->set_started_ns(state_->started_ns);
  response->set_frames_processed(s.frames_processed);
  response->set_frames_dropped(s.frames_dropped);
  return grpc::Status::OK;
}

}  // namespace reacq::server
