// Frame sources of reacq-stream (a video file, a folder or glob of images, a camera device, a
// network stream) and the per-frame robot poses of a CSV file. No gRPC here.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/common/status.h"

namespace reacq::stream {

struct SourceFrame {
  cv::Mat image;     // BGR or grey, 8-bit
  int number = 0;    // 1-based, in source order (restarts at 1 when looping)
  std::string name;  // image lists: the file's name ("000042.jpg"); else empty
  double media_time_s =
      0.0;  // video: its timestamp; images: (number - 1) / images_fps; live: since open
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // False at the end of the source (or when a live source fails).
  virtual bool Read(SourceFrame* frame) = 0;
  // Back to the first frame (for --loop); false when the source cannot rewind (live).
  virtual bool Rewind() = 0;
  virtual bool live() const = 0;
  // Frames per second of the source when it says (videos, cameras), else 0.
  virtual double fps() const = 0;
  virtual std::string Describe() const = 0;
};

// Opens `spec`: a directory (its images, sorted by name), a glob pattern ("frames/*.jpg"), an
// image file, a video file, a device ("/dev/video0", or a bare index "0"), or a URL
// ("rtsp://...", "http://..."). `images_fps` sets the media time of image lists (0 = 1 fps).
// Errors: NOT_FOUND (no such file, no image matches), INVALID_ARGUMENT (cannot be opened).
StatusOr<std::unique_ptr<FrameSource>> OpenSource(const std::string& spec, double images_fps);

struct RobotPose {
  double x_m = 0, y_m = 0, z_m = 0;
  double roll_rad = 0, pitch_rad = 0, yaw_rad = 0;
};

// Robot poses by time or by frame number, from a CSV file of rows
//   timestamp,x,y,z,roll,pitch,yaw      (seconds, metres, radians; commas or spaces)
// with an optional header line. A header whose first column is "frame" keys the rows by 1-based
// frame number instead. Timestamps below 1e9 are seconds from the start of the source (its
// media time); larger ones are Unix seconds, compared with the frame's capture time.
class PoseTable {
 public:
  static StatusOr<PoseTable> Load(const std::string& path);
  // The row nearest to the frame, or none when the nearest is more than max_gap_s (or, keyed by
  // frame, not that frame) away.
  std::optional<RobotPose> Lookup(const SourceFrame& frame, double capture_unix_s,
                                  double max_gap_s) const;
  size_t size() const { return keys_.size(); }
  bool by_frame() const { return by_frame_; }

 private:
  bool by_frame_ = false;
  bool unix_times_ = false;
  std::vector<double> keys_;  // sorted
  std::vector<RobotPose> poses_;
};

}  // namespace reacq::stream
