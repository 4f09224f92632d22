// Helpers of core/tracking shared by track.cc and the backends (backend.cc); not for other users.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "core/camera/camera.h"
#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"
#include "core/tracking/track.h"

namespace reacq::tracking_internal {

// Up to `max_points` corners (goodFeaturesToTrack) inside `polygon` shrunk to `inset` of its size
// about its centroid; none where the grey levels barely vary.
std::vector<cv::Point2f> Corners(const cv::Mat& grey, const Polygon& polygon, int max_points,
                                 double inset);

// Tops `ring` up to options.ring_max_points with corners around `polygon` (observed px) on
// `grey`, when fewer than half are left.
void TopUpRing(std::vector<RingPoint>* ring, const cv::Mat& grey, const Polygon& polygon,
               const CameraCalibration& camera, const Homography& frame_from_teach,
               const TrackOptions& options);

// Pyramidal Lucas-Kanade of `points` from `prev` to `cur`, forward-backward checked; kept[i] is
// where points[index[i]] went.
struct Flow {
  std::vector<cv::Point2f> kept;
  std::vector<size_t> index;
};
// `guess`, when not empty, is where each point is expected (the motion prior), the forward
// flow's starting point.
Flow FlowPoints(const std::vector<cv::Mat>& prev, const std::vector<cv::Mat>& cur,
                const std::vector<cv::Point2f>& points, int frame_width, int frame_height,
                const TrackOptions& options, const std::vector<cv::Point2f>& guess = {});

// The polygon's bounding box, rounded and clipped to `size`.
cv::Rect ClippedBox(const Polygon& polygon, const cv::Size& size);
double RectIoU(const cv::Rect& a, const cv::Rect& b);

}  // namespace reacq::tracking_internal
