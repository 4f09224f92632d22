// Camera calibration: pinhole intrinsics plus OpenCV's radial/tangential distortion model
// (k1, k2, p1, p2, k3). Points are undistorted before homography estimation and model points
// are re-distorted before the inlier test (paper Alg. 1, lines 3 and 11). A camera with no
// calibration is ideal: both operations are the identity.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/common/status.h"

namespace reacq {

struct CameraCalibration {
  double fx = 0.0;  // focal length, px
  double fy = 0.0;  // focal length, px
  double cx = 0.0;  // principal point, px
  double cy = 0.0;  // principal point, px
  // OpenCV order: k1, k2, p1, p2, k3. All zero = no distortion.
  std::array<double, 5> distortion{0, 0, 0, 0, 0};

  // Ideal camera: no intrinsics given (fx == 0). Undistort/Distort are the identity.
  bool IsIdeal() const { return fx == 0.0 && fy == 0.0; }
  bool HasDistortion() const;
  // Finite values, positive focal lengths (or all-zero for ideal).
  Status Check() const;
};

// Every parameter equal.
bool SameCalibration(const CameraCalibration& a, const CameraCalibration& b);

// Undistorted points stay in pixel units of the same camera (K applied back), so thresholds in
// px mean the same before and after.
cv::Point2d UndistortPoint(const CameraCalibration& camera, const cv::Point2d& distorted);
cv::Point2d DistortPoint(const CameraCalibration& camera, const cv::Point2d& undistorted);
std::vector<cv::Point2d> UndistortPoints(const CameraCalibration& camera,
                                         const std::vector<cv::Point2d>& distorted);
std::vector<cv::Point2d> DistortPoints(const CameraCalibration& camera,
                                       const std::vector<cv::Point2d>& undistorted);

// Reads an OpenCV FileStorage YAML/XML file with `camera_matrix` (3x3) and
// `distortion_coefficients` (1x4, 1x5 or more; only the first five are used).
StatusOr<CameraCalibration> LoadCalibrationFile(const std::string& path);

}  // namespace reacq
