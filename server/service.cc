// ReacquisitionService: its state, the admission of its streams (Detect, Watch), their shutdown
// and the metrics collected at scrape time. The parts by role: detect_reactor.cc (the Detect
// stream), watch_reactor.cc and watch_hub.cc (Watch), frame_processing.cc (one frame), and
// unary_handlers.cc (Teach and the other unary calls); service_state.h is what they share.
#include "server/service.h"

#include <spdlog/spdlog.h>

#include <mutex>

#include "server/detect_reactor.h"
#include "server/server_metrics.h"
#include "server/service_state.h"
#include "server/status_mapping.h"
#include "server/watch_reactor.h"

namespace reacq::server {

// ---------------------------------------------------------------------------------------------

ReacquisitionService::ReacquisitionService(Reacquirer* engine, const ServerOptions& options,
                                           Metrics* metrics, bool shared_store)
    : state_(std::make_unique<ServiceState>(engine, options, metrics)) {
  state_->shared_store = shared_store;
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
  return NewDetectReactor(state_.get(), context);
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
  if (state_->shared_store && !state_->ReceivedRecently(*camera)) {
    // In a fleet behind one address, the watcher may have reached a server the camera does not
    // stream to: it would wait forever. Said at once instead.
    refusal = grpc::Status(
        grpc::StatusCode::FAILED_PRECONDITION,
        "camera '" + *camera + "' has sent this server no frame in the last " +
            std::to_string(static_cast<int>(kWatchRecentFrameS)) +
            " s: Watch is served by the server that receives the camera's Detect stream (in a "
            "fleet, connect the watcher to that server, e.g. with session affinity on the "
            "camera), and only while it streams");
    spdlog::warn("watch stream refused: peer={} camera={} reason=\"{}\"", context->peer(),
                 *camera, refusal.error_message());
    return new RefusedReactor<grpc::ServerWriteReactor<v1::WatchResponse>>(refusal);
  }
  if (!state_->AdmitStream(/*detect=*/false, &refusal)) {
    spdlog::warn("watch stream refused: peer={} reason=\"{}\"", context->peer(),
                 refusal.error_message());
    return new RefusedReactor<grpc::ServerWriteReactor<v1::WatchResponse>>(refusal);
  }
  return NewWatchReactor(state_.get(), context, *camera, request->omit_image());
}

}  // namespace reacq::server
