// One camera frame as the engine receives it (Teach and Detect).
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "core/camera/camera.h"
#include "core/model/model.h"

namespace reacq {

struct Frame {
  cv::Mat image;  // BGR or grey, 8-bit
  std::string camera_id = "default";
  int64_t timestamp_ns = 0;
  std::optional<Pose6D> robot_pose;
  // When set, registered for camera_id (replacing an earlier one) before the frame is used.
  std::optional<CameraCalibration> calibration;
};

}  // namespace reacq
