#include "core/geometry/polygon.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <opencv2/imgproc.hpp>

namespace reacq {

double SignedArea(const Polygon& polygon) {
  const size_t n = polygon.size();
  if (n < 3) return 0.0;
  double twice = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const cv::Point2d& a = polygon[i];
    const cv::Point2d& b = polygon[(i + 1) % n];
    twice += a.x * b.y - b.x * a.y;
  }
  return 0.5 * twice;
}

double Area(const Polygon& polygon) { return std::abs(SignedArea(polygon)); }

namespace {

double Cross(const cv::Point2d& o, const cv::Point2d& a, const cv::Point2d& b) {
  return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
}

bool OnSegment(const cv::Point2d& p, const cv::Point2d& q, const cv::Point2d& r) {
  return std::min(p.x, r.x) <= q.x && q.x <= std::max(p.x, r.x) && std::min(p.y, r.y) <= q.y &&
         q.y <= std::max(p.y, r.y);
}

int Sign(double v) { return (v > 0) - (v < 0); }

bool SegmentsIntersect(const cv::Point2d& p1, const cv::Point2d& p2, const cv::Point2d& p3,
                       const cv::Point2d& p4) {
  const int d1 = Sign(Cross(p3, p4, p1));
  const int d2 = Sign(Cross(p3, p4, p2));
  const int d3 = Sign(Cross(p1, p2, p3));
  const int d4 = Sign(Cross(p1, p2, p4));
  if (d1 * d2 < 0 && d3 * d4 < 0) return true;
  if (d1 == 0 && OnSegment(p3, p1, p4)) return true;
  if (d2 == 0 && OnSegment(p3, p2, p4)) return true;
  if (d3 == 0 && OnSegment(p1, p3, p2)) return true;
  if (d4 == 0 && OnSegment(p1, p4, p2)) return true;
  return false;
}

}  // namespace

bool IsSimple(const Polygon& polygon) {
  const size_t n = polygon.size();
  if (n < 3) return false;
  for (size_t i = 0; i < n; ++i) {
    const cv::Point2d& a1 = polygon[i];
    const cv::Point2d& a2 = polygon[(i + 1) % n];
    if (a1 == a2) return false;  // repeated vertex: a zero-length edge
    for (size_t j = i + 1; j < n; ++j) {
      // Adjacent edges share a vertex by construction; skip them.
      if (j == i + 1 || (i == 0 && j == n - 1)) continue;
      const cv::Point2d& b1 = polygon[j];
      const cv::Point2d& b2 = polygon[(j + 1) % n];
      if (SegmentsIntersect(a1, a2, b1, b2)) return false;
    }
  }
  // Adjacent edges folding back on each other (a spike) also make it non-simple.
  for (size_t i = 0; i < n; ++i) {
    const cv::Point2d& prev = polygon[(i + n - 1) % n];
    const cv::Point2d& cur = polygon[i];
    const cv::Point2d& next = polygon[(i + 1) % n];
    if (Cross(prev, cur, next) == 0.0) {
      const cv::Point2d u = cur - prev;
      const cv::Point2d v = next - cur;
      if (u.dot(v) < 0) return false;
    }
  }
  return true;
}

bool IsConvex(const Polygon& polygon) {
  const size_t n = polygon.size();
  if (n < 3) return false;
  int sign = 0;
  for (size_t i = 0; i < n; ++i) {
    const double c = Cross(polygon[i], polygon[(i + 1) % n], polygon[(i + 2) % n]);
    const int s = Sign(c);
    if (s == 0) continue;
    if (sign == 0) {
      sign = s;
    } else if (s != sign) {
      return false;
    }
  }
  return sign != 0 && IsSimple(polygon);
}

bool PointInPolygon(const Polygon& polygon, const cv::Point2d& p) {
  bool inside = false;
  const size_t n = polygon.size();
  for (size_t i = 0, j = n - 1; i < n; j = i++) {
    const cv::Point2d& a = polygon[i];
    const cv::Point2d& b = polygon[j];
    if ((a.y > p.y) != (b.y > p.y)) {
      const double x = (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x;
      if (p.x < x) inside = !inside;
    }
  }
  return inside;
}

cv::Rect2d BoundingBox(const Polygon& polygon) {
  if (polygon.empty()) return {};
  double x0 = polygon[0].x, x1 = polygon[0].x, y0 = polygon[0].y, y1 = polygon[0].y;
  for (const auto& p : polygon) {
    x0 = std::min(x0, p.x);
    x1 = std::max(x1, p.x);
    y0 = std::min(y0, p.y);
    y1 = std::max(y1, p.y);
  }
  return {x0, y0, x1 - x0, y1 - y0};
}

cv::Point2d Centroid(const Polygon& polygon) {
  const double a = SignedArea(polygon);
  if (std::abs(a) < 1e-12) {
    cv::Point2d mean(0, 0);
    for (const auto& p : polygon) mean += p;
    return polygon.empty() ? mean : mean * (1.0 / static_cast<double>(polygon.size()));
  }
  double cx = 0, cy = 0;
  const size_t n = polygon.size();
  for (size_t i = 0; i < n; ++i) {
    const cv::Point2d& p = polygon[i];
    const cv::Point2d& q = polygon[(i + 1) % n];
    const double f = p.x * q.y - q.x * p.y;
    cx += (p.x + q.x) * f;
    cy += (p.y + q.y) * f;
  }
  return {cx / (6.0 * a), cy / (6.0 * a)};
}

Polygon ScaledAboutCentroid(const Polygon& polygon, double factor) {
  const cv::Point2d c = Centroid(polygon);
  Polygon out;
  out.reserve(polygon.size());
  for (const cv::Point2d& p : polygon) out.push_back(c + factor * (p - c));
  return out;
}

Polygon ConvexHull(const Polygon& polygon) {
  if (polygon.size() < 3) return polygon;
  std::vector<cv::Point2f> in(polygon.begin(), polygon.end());
  std::vector<cv::Point2f> hull;
  cv::convexHull(in, hull, /*clockwise=*/false);
  return Polygon(hull.begin(), hull.end());
}

double ConvexIntersectionArea(const Polygon& a, const Polygon& b) {
  if (a.size() < 3 || b.size() < 3) return 0.0;
  std::vector<cv::Point2f> pa(a.begin(), a.end());
  std::vector<cv::Point2f> pb(b.begin(), b.end());
  std::vector<cv::Point2f> inter;
  try {
    const float area = cv::intersectConvexConvex(pa, pb, inter, true);
    return std::max(0.0f, area);
  } catch (const cv::Exception&) {
    return 0.0;
  }
}

double HullIoU(const Polygon& a, const Polygon& b) {
  const Polygon ha = ConvexHull(a);
  const Polygon hb = ConvexHull(b);
  const double inter = ConvexIntersectionArea(ha, hb);
  const double uni = Area(ha) + Area(hb) - inter;
  return uni > 0 ? inter / uni : 0.0;
}

double BoxIoU(const cv::Rect2d& a, const cv::Rect2d& b) {
  const double x0 = std::max(a.x, b.x);
  const double y0 = std::max(a.y, b.y);
  const double x1 = std::min(a.x + a.width, b.x + b.width);
  const double y1 = std::min(a.y + a.height, b.y + b.height);
  const double inter = std::max(0.0, x1 - x0) * std::max(0.0, y1 - y0);
  const double uni = a.area() + b.area() - inter;
  return uni > 0 ? inter / uni : 0.0;
}

Polygon RectPolygon(const cv::Rect2d& r) {
  return {{r.x, r.y}, {r.x + r.width, r.y}, {r.x + r.width, r.y + r.height}, {r.x, r.y + r.height}};
}

Status ValidateGesture(const Polygon& polygon, int image_width, int image_height) {
  if (polygon.size() < 3) {
    return InvalidArgument("gesture polygon has " + std::to_string(polygon.size()) +
                           " point(s); it needs at least 3");
  }
  for (size_t i = 0; i < polygon.size(); ++i) {
    if (!std::isfinite(polygon[i].x) || !std::isfinite(polygon[i].y)) {
      return InvalidArgument("gesture polygon point " + std::to_string(i) + " is not finite");
    }
  }
  // All vertices on one line (or one point) is a zero-area gesture, not a self-intersecting one,
  // although its edges overlap: say so (polygon_test ValidateGestureTest.ZeroArea).
  const double hull_area = Area(ConvexHull(polygon));
  if (hull_area < 1.0) {
    std::ostringstream m;
    m << "gesture polygon has zero area (" << hull_area << " px^2: its points are collinear)";
    return InvalidArgument(m.str());
  }
  if (!IsSimple(polygon)) {
    return InvalidArgument("gesture polygon is self-intersecting (its edges cross or touch)");
  }
  const double area = Area(polygon);
  if (area < 1.0) {
    std::ostringstream m;
    m << "gesture polygon has zero area (" << area << " px^2)";
    return InvalidArgument(m.str());
  }
  const double margin = 0.5;
  for (size_t i = 0; i < polygon.size(); ++i) {
    const cv::Point2d& p = polygon[i];
    if (p.x < -margin || p.y < -margin || p.x > image_width - 1 + margin + 1 ||
        p.y > image_height - 1 + margin + 1) {
      std::ostringstream m;
      m << "gesture polygon point " << i << " (" << p.x << ", " << p.y
        << ") is outside the " << image_width << "x" << image_height << " image";
      return InvalidArgument(m.str());
    }
  }
  return Status::Ok();
}

}  // namespace reacq
