#include "server/detect_reactor.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <deque>
#include <optional>
#include <utility>

#include "server/server_metrics.h"
#include "server/service_state.h"
#include "server/status_mapping.h"

namespace reacq::server {
namespace {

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
      : state_(state),
        context_(context),
        id_(state->next_stream_id++),
        peer_(context->peer()),
        may_calibrate_(state->HasAdminScope(*context)) {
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
          queue_.push_back(Pending{std::move(*request_.mutable_frame()), WallClockNs(), bytes});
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
      return state_->ProcessFrame(pending.frame, pending.receive_ns, id_, may_calibrate_,
                                  &response);
    });
    {
      const std::string camera = CameraLabel(pending.frame.camera_id());
      const bool ok = status.ok();
      state_->metrics->Add(ok ? kFramesProcessed : kFramesFailed, {{"camera", camera}});
      state_->metrics->Observe(kDetectProcessing, {}, MsSince(t0) / 1000.0);
      // Arrival at the server to the response being ready to write: queueing included.
      state_->metrics->Observe(kDetectLatency, {}, (WallClockNs() - pending.receive_ns) * 1e-9);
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
  const bool may_calibrate_;    // the token has the admin scope: Frame.calibration is honoured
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

}  // namespace

grpc::ServerBidiReactor<v1::DetectRequest, v1::DetectResponse>* NewDetectReactor(
    ServiceState* state, grpc::CallbackServerContext* context) {
  return new DetectReactor(state, context);
}

}  // namespace reacq::server
