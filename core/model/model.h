// Object, Model and View (paper Sec. 3, ALGORITHM.md "Objects, models, views"), and the
// versioned byte serialisation of a whole object.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/common/status.h"
#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"

namespace reacq {

// Robot body pose in the world: position in metres, orientation as roll/pitch/yaw in radians.
struct Pose6D {
  double x_m = 0, y_m = 0, z_m = 0;
  double roll_rad = 0, pitch_rad = 0, yaw_rad = 0;
  Status Check() const;  // all finite
};

double DistanceM(const Pose6D& a, const Pose6D& b);

struct View {
  int64_t id = 0;                  // unique within the object
  int64_t timestamp_ns = 0;        // capture time of its frame
  std::string camera_id;
  bool from_user = false;          // true for the teach gesture, false for a virtual gesture
  Polygon gesture;                 // the gesture in its frame, px as observed
  // The original teach gesture reconstituted in this view, undistorted px: the polygon the
  // engine reports, mapped by frame_from_view.
  Polygon teach_gesture_undistorted;
  Homography teach_from_view = Homography::eye();  // undistorted px -> teach view undistorted px
  std::optional<Pose6D> robot_pose;
  int image_width = 0;
  int image_height = 0;
  // Keypoints: observed and undistorted positions, 8-bit descriptors (N x 128, CV_8U).
  std::vector<cv::Point2d> points;
  std::vector<cv::Point2d> points_undistorted;
  cv::Mat descriptors;
  // Linear scale of this view relative to the teach view (1 for the teach view).
  double scale_to_teach = 1.0;

  int num_keypoints() const { return static_cast<int>(points.size()); }
};

struct LastSeen {
  int64_t timestamp_ns = 0;
  std::string camera_id;
  Polygon polygon;  // reported region, px
  double confidence = 0.0;
  int64_t view_id = 0;
  std::optional<Pose6D> robot_pose;
};

// Approximate world placement: the robot position when the object was seen, and the world
// heading from the robot to the object (robot yaw plus the camera bearing of the region's centre
// when the camera is calibrated). An estimate, not a measured 3-D position.
struct WorldEstimate {
  double x_m = 0, y_m = 0, z_m = 0;
  double heading_rad = 0;
};

struct Object {
  int64_t id = 0;
  std::string name;
  int64_t created_ns = 0;
  std::vector<View> views;  // views[0] is the teach view
  int64_t next_view_id = 1;
  std::optional<LastSeen> last_seen;
  std::optional<WorldEstimate> world;
};

// Versioned binary format (magic "RQOB", little-endian). Deserialize rejects other magic or an
// unknown version with DATA_LOSS / FAILED_PRECONDITION and never reads past the end.
constexpr uint32_t kObjectFormatVersion = 1;
std::string SerializeObject(const Object& object);
StatusOr<Object> DeserializeObject(const std::string& bytes);
std::string SerializeView(const View& view);
StatusOr<View> DeserializeView(const std::string& bytes);

}  // namespace reacq
