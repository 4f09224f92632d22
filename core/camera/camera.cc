#include "core/camera/camera.h"

#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/persistence.hpp>

namespace reacq {

bool CameraCalibration::HasDistortion() const {
  for (double d : distortion) {
    if (d != 0.0) return true;
  }
  return false;
}

Status CameraCalibration::Check() const {
  const double values[] = {fx, fy, cx, cy, distortion[0], distortion[1], distortion[2],
                           distortion[3], distortion[4]};
  for (double v : values) {
    if (!std::isfinite(v)) return InvalidArgument("camera calibration has a non-finite value");
  }
  if (IsIdeal()) {
    if (HasDistortion()) {
      return InvalidArgument("camera calibration has distortion but no focal length (fx=fy=0)");
    }
    return Status::Ok();
  }
  if (fx <= 0.0) return InvalidArgument("camera calibration fx=" + std::to_string(fx) + " must be > 0");
  if (fy <= 0.0) return InvalidArgument("camera calibration fy=" + std::to_string(fy) + " must be > 0");
  return Status::Ok();
}

namespace {

// Forward model of OpenCV (normalised coordinates in, normalised distorted out).
cv::Point2d DistortNormalised(const std::array<double, 5>& d, double x, double y) {
  const double r2 = x * x + y * y;
  const double radial = 1.0 + d[0] * r2 + d[1] * r2 * r2 + d[4] * r2 * r2 * r2;
  const double xd = x * radial + 2.0 * d[2] * x * y + d[3] * (r2 + 2.0 * x * x);
  const double yd = y * radial + d[2] * (r2 + 2.0 * y * y) + 2.0 * d[3] * x * y;
  return {xd, yd};
}

}  // namespace

cv::Point2d DistortPoint(const CameraCalibration& camera, const cv::Point2d& undistorted) {
  if (camera.IsIdeal() || !camera.HasDistortion()) return undistorted;
  const double x = (undistorted.x - camera.cx) / camera.fx;
  const double y = (undistorted.y - camera.cy) / camera.fy;
  const cv::Point2d nd = DistortNormalised(camera.distortion, x, y);
  return {nd.x * camera.fx + camera.cx, nd.y * camera.fy + camera.cy};
}

bool SameCalibration(const CameraCalibration& a, const CameraCalibration& b) {
  return a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy &&
         a.distortion == b.distortion;
}

cv::Point2d UndistortPoint(const CameraCalibration& camera, const cv::Point2d& distorted) {
  if (camera.IsIdeal() || !camera.HasDistortion()) return distorted;
  const double xd = (distorted.x - camera.cx) / camera.fx;
  const double yd = (distorted.y - camera.cy) / camera.fy;
  // Fixed-point iteration (as cv::undistortPoints) for a starting point, then Newton steps: the
  // fixed point alone converges slowly in the corners of wide-angle lenses (4e-5 px after 20
  // iterations at the corners of a 640x480 frame with k1 = -0.32; camera_test round trip).
  double x = xd;
  double y = yd;
  for (int i = 0; i < 20; ++i) {
    const cv::Point2d p = DistortNormalised(camera.distortion, x, y);
    const double ex = p.x - xd;
    const double ey = p.y - yd;
    x -= ex;
    y -= ey;
    if (ex * ex + ey * ey < 1e-24) break;
  }
  const auto& d = camera.distortion;
  for (int i = 0; i < 10; ++i) {
    const cv::Point2d p = DistortNormalised(d, x, y);
    const double ex = p.x - xd;
    const double ey = p.y - yd;
    if (ex * ex + ey * ey < 1e-30) break;
    // Jacobian of the forward model at (x, y).
    const double r2 = x * x + y * y;
    const double radial = 1.0 + d[0] * r2 + d[1] * r2 * r2 + d[4] * r2 * r2 * r2;
    const double dradial = d[0] + 2.0 * d[1] * r2 + 3.0 * d[4] * r2 * r2;  // d radial / d r2
    const double j00 = radial + 2.0 * x * x * dradial + 2.0 * d[2] * y + 6.0 * d[3] * x;
    const double j01 = 2.0 * x * y * dradial + 2.0 * d[2] * x + 2.0 * d[3] * y;
    const double j10 = 2.0 * x * y * dradial + 2.0 * d[2] * x + 2.0 * d[3] * y;
    const double j11 = radial + 2.0 * y * y * dradial + 6.0 * d[2] * y + 2.0 * d[3] * x;
    const double det = j00 * j11 - j01 * j10;
    if (!(std::abs(det) > 1e-12)) break;  // outside the invertible part of the model
    x -= (j11 * ex - j01 * ey) / det;
    y -= (-j10 * ex + j00 * ey) / det;
  }
  return {x * camera.fx + camera.cx, y * camera.fy + camera.cy};
}

std::vector<cv::Point2d> UndistortPoints(const CameraCalibration& camera,
                                         const std::vector<cv::Point2d>& distorted) {
  std::vector<cv::Point2d> out;
  out.reserve(distorted.size());
  for (const auto& p : distorted) out.push_back(UndistortPoint(camera, p));
  return out;
}

std::vector<cv::Point2d> DistortPoints(const CameraCalibration& camera,
                                       const std::vector<cv::Point2d>& undistorted) {
  std::vector<cv::Point2d> out;
  out.reserve(undistorted.size());
  for (const auto& p : undistorted) out.push_back(DistortPoint(camera, p));
  return out;
}

StatusOr<CameraCalibration> LoadCalibrationFile(const std::string& path) {
  try {
    cv::FileStorage fs(path, cv::FileStorage::READ);
    if (!fs.isOpened()) return NotFound("cannot open calibration file " + path);
    cv::Mat k;
    cv::Mat d;
    fs["camera_matrix"] >> k;
    fs["distortion_coefficients"] >> d;
    if (k.empty()) return InvalidArgument(path + ": no 'camera_matrix' node");
    if (k.rows != 3 || k.cols != 3) return InvalidArgument(path + ": camera_matrix is not 3x3");
    k.convertTo(k, CV_64F);
    CameraCalibration c;
    c.fx = k.at<double>(0, 0);
    c.fy = k.at<double>(1, 1);
    c.cx = k.at<double>(0, 2);
    c.cy = k.at<double>(1, 2);
    if (!d.empty()) {
      d.convertTo(d, CV_64F);
      d = d.reshape(1, 1);
      for (int i = 0; i < std::min(5, d.cols); ++i) c.distortion[i] = d.at<double>(0, i);
    }
    REACQ_RETURN_IF_ERROR(c.Check());
    return c;
  } catch (const cv::Exception& e) {
    return InvalidArgument(path + ": not a valid OpenCV calibration file: " + e.what());
  }
}

}  // namespace reacq
