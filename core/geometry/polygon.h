// Polygon utilities on image points (px): area, simplicity, convexity, point-in-polygon, IoU.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "core/common/status.h"

namespace reacq {

using Polygon = std::vector<cv::Point2d>;

// Signed shoelace area, px^2: positive when the vertices run counter-clockwise in a y-up frame
// (clockwise on screen, y down).
double SignedArea(const Polygon& polygon);
double Area(const Polygon& polygon);
// True when no two non-adjacent edges intersect or touch.
bool IsSimple(const Polygon& polygon);
bool IsConvex(const Polygon& polygon);
bool PointInPolygon(const Polygon& polygon, const cv::Point2d& p);
cv::Rect2d BoundingBox(const Polygon& polygon);
cv::Point2d Centroid(const Polygon& polygon);
Polygon ConvexHull(const Polygon& polygon);
// The polygon scaled by `factor` about its Centroid (grown when factor > 1).
Polygon ScaledAboutCentroid(const Polygon& polygon, double factor);
// Area of intersection of two convex polygons, px^2.
double ConvexIntersectionArea(const Polygon& a, const Polygon& b);
// IoU of the convex hulls of two polygons (exact for convex input).
double HullIoU(const Polygon& a, const Polygon& b);
double BoxIoU(const cv::Rect2d& a, const cv::Rect2d& b);
Polygon RectPolygon(const cv::Rect2d& r);

// Validates a user gesture against an image of the given size: at least 3 points, finite
// coordinates, simple (not self-intersecting), non-zero area, and inside the image (each
// vertex within the image, allowing half a pixel at the borders).
Status ValidateGesture(const Polygon& polygon, int image_width, int image_height);

}  // namespace reacq
