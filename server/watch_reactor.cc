#include "server/watch_reactor.h"

#include <spdlog/spdlog.h>

#include <memory>
#include <optional>
#include <utility>

#include "server/service_state.h"

namespace reacq::server {
namespace {

// ---------------------------------------------------------------------------------------------
// Watch: the latest processed frame of a camera, latest wins.
class WatchReactor final : public grpc::ServerWriteReactor<v1::WatchResponse>,
                           public WatchSubscriber {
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

  bool wants_image() const override { return !omit_image_; }

  // From the hub (its lock held).
  void Offer(const std::shared_ptr<const Published>& published) override {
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
  void Close() override {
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

}  // namespace

grpc::ServerWriteReactor<v1::WatchResponse>* NewWatchReactor(ServiceState* state,
                                                             grpc::CallbackServerContext* context,
                                                             std::string camera_id,
                                                             bool omit_image) {
  return new WatchReactor(state, context, std::move(camera_id), omit_image);
}

}  // namespace reacq::server
