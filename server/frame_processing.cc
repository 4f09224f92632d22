// Frame processing (ServiceState::ProcessFrame): decode and validate a frame, detect, cache it
// for Teach by reference, and publish the result (with a JPEG when a watcher wants the image) to
// the camera's Watch streams.
#include <spdlog/spdlog.h>

#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "server/service_state.h"

namespace reacq::server {
namespace {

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

Status FrameContext(const Status& status, const v1::Frame& frame) {
  if (frame.sequence() == 0) return status;
  return Status(status.code(),
                "frame sequence " + std::to_string(frame.sequence()) + ": " + status.message());
}

}  // namespace

Status ServiceState::ProcessFrame(const v1::Frame& proto, int64_t receive_ns, uint64_t stream_id,
                                  bool may_calibrate, v1::DetectResponse* out) {
  const auto t0 = std::chrono::steady_clock::now();
  if (proto.has_calibration() && !may_calibrate) {
    return FrameContext(
        PermissionDenied("frame.calibration replaces the camera's calibration and needs an admin "
                         "token (as RegisterCamera does); send frames without it, or register "
                         "the camera once with an admin token"),
        proto);
  }
  StatusOr<Frame> frame = FrameFromProto(proto, frame_limits, receive_ns);
  if (!frame.ok()) return FrameContext(frame.status(), proto);
  if (options.fault_hook) options.fault_hook("frame");
  StatusOr<DetectResult> result = engine->Detect(*frame);
  if (!result.ok()) return FrameContext(result.status(), proto);
  const uint64_t frame_id = next_frame_id++;
  NoteFrameReceived(frame->camera_id);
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

}  // namespace reacq::server
