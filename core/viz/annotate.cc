#include "core/viz/annotate.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace reacq {

cv::Mat ToBgr(const cv::Mat& image) {
  cv::Mat out;
  if (image.channels() == 1) {
    cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, out, cv::COLOR_BGRA2BGR);
  } else {
    out = image.clone();
  }
  if (out.depth() != CV_8U) out.convertTo(out, CV_8U, 1.0 / 257.0);
  return out;
}

void DrawLabelledPolygon(cv::Mat* bgr, const Polygon& polygon, const std::string& label,
                         const cv::Scalar& color) {
  if (polygon.size() < 2 || bgr->empty()) return;
  const int side = std::max(bgr->cols, bgr->rows);
  const int thickness = std::max(2, side / 320);
  std::vector<cv::Point> pts;
  for (const auto& p : polygon) {
    pts.emplace_back(static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y)));
  }
  cv::polylines(*bgr, std::vector<std::vector<cv::Point>>{pts}, true, color, thickness,
                cv::LINE_AA);
  if (label.empty()) return;
  const double font_scale = std::max(0.45, side / 1400.0);
  int baseline = 0;
  const cv::Size text =
      cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, font_scale, 1 + thickness / 3, &baseline);
  cv::Point anchor = *std::min_element(pts.begin(), pts.end(), [](const cv::Point& a, const cv::Point& b) {
    return a.y + a.x * 0.01 < b.y + b.x * 0.01;
  });
  anchor.x = std::clamp(anchor.x, 0, std::max(0, bgr->cols - text.width - 6));
  anchor.y = std::clamp(anchor.y - 4, text.height + 6, std::max(text.height + 6, bgr->rows - 1));
  const cv::Rect tag(anchor.x, anchor.y - text.height - 6, text.width + 6, text.height + 6 + baseline / 2);
  cv::rectangle(*bgr, tag & cv::Rect(0, 0, bgr->cols, bgr->rows), color, cv::FILLED);
  const double luma = 0.114 * color[0] + 0.587 * color[1] + 0.299 * color[2];
  const cv::Scalar ink = luma > 140 ? cv::Scalar(0, 0, 0) : cv::Scalar(255, 255, 255);
  cv::putText(*bgr, label, cv::Point(anchor.x + 3, anchor.y - 3), cv::FONT_HERSHEY_SIMPLEX,
              font_scale, ink, 1 + thickness / 3, cv::LINE_AA);
}

cv::Scalar ColorForId(int64_t id) {
  static const cv::Scalar kPalette[] = {
      {60, 60, 230},  {80, 200, 60},  {230, 150, 40}, {40, 200, 230}, {200, 80, 200},
      {200, 200, 60}, {120, 80, 240}, {60, 160, 160}, {160, 100, 60}, {100, 220, 160},
  };
  const size_t n = sizeof(kPalette) / sizeof(kPalette[0]);
  return kPalette[static_cast<size_t>((id < 0 ? -id : id)) % n];
}

}  // namespace reacq
