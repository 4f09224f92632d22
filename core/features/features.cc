#include "core/features/features.h"

#include <algorithm>
#include <cmath>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

namespace reacq {

Status FeatureOptions::Check() const {
  if (max_features < 0) {
    return InvalidArgument("features.max_features = " + std::to_string(max_features) +
                           " must be >= 0 (0 = all)");
  }
  if (octave_layers < 1 || octave_layers > 10) {
    return InvalidArgument("features.octave_layers = " + std::to_string(octave_layers) +
                           " must be in [1, 10]");
  }
  if (!(contrast_threshold > 0.0 && contrast_threshold < 1.0)) {
    std::ostringstream m;
    m << "features.contrast_threshold = " << contrast_threshold << " must be in (0, 1)";
    return InvalidArgument(m.str());
  }
  if (!(edge_threshold > 1.0)) {
    std::ostringstream m;
    m << "features.edge_threshold = " << edge_threshold << " must be > 1";
    return InvalidArgument(m.str());
  }
  if (!(sigma > 0.0 && sigma < 10.0)) {
    std::ostringstream m;
    m << "features.sigma = " << sigma << " must be in (0, 10)";
    return InvalidArgument(m.str());
  }
  if (max_view_keypoints < 0) {
    return InvalidArgument("features.max_view_keypoints = " + std::to_string(max_view_keypoints) +
                           " must be >= 0 (0 = all)");
  }
  if (max_working_side_px != 0 && max_working_side_px < 64) {
    return InvalidArgument("features.max_working_side_px = " + std::to_string(max_working_side_px) +
                           " must be 0 (off) or >= 64");
  }
  return Status::Ok();
}

namespace {

StatusOr<cv::Mat> ToGray8(const cv::Mat& image) {
  if (image.empty()) return InvalidArgument("image is empty");
  cv::Mat src = image;
  if (src.depth() != CV_8U) {
    if (src.depth() == CV_16U) {
      src.convertTo(src, CV_8U, 1.0 / 257.0);
    } else {
      return InvalidArgument("image depth " + std::to_string(src.depth()) +
                             " is not supported (8- or 16-bit unsigned)");
    }
  }
  cv::Mat gray;
  switch (src.channels()) {
    case 1: gray = src; break;
    case 3: cv::cvtColor(src, gray, cv::COLOR_BGR2GRAY); break;
    case 4: cv::cvtColor(src, gray, cv::COLOR_BGRA2GRAY); break;
    default:
      return InvalidArgument("image has " + std::to_string(src.channels()) +
                             " channels (1, 3 or 4 supported)");
  }
  return gray;
}

}  // namespace

StatusOr<FeatureSet> ExtractFeatures(const cv::Mat& image, const FeatureOptions& options) {
  StatusOr<cv::Mat> gray_or = ToGray8(image);
  if (!gray_or.ok()) return gray_or.status();
  const cv::Mat& gray = *gray_or;
  FeatureSet out;
  out.image_width = gray.cols;
  out.image_height = gray.rows;
  try {
    cv::Mat input = gray;
    double factor = 1.0;  // working px per frame px (x; y the same but for rounding)
    double factor_y = 1.0;
    const int long_side = std::max(gray.cols, gray.rows);
    if (options.max_working_side_px > 0 && long_side > options.max_working_side_px) {
      factor = static_cast<double>(options.max_working_side_px) / long_side;
      const cv::Size working(std::max(1, static_cast<int>(std::lround(gray.cols * factor))),
                             std::max(1, static_cast<int>(std::lround(gray.rows * factor))));
      cv::resize(cv::Mat(input), input, working, 0, 0, cv::INTER_AREA);
      // The exact ratio per axis after rounding (cv::resize maps pixel centres with it).
      factor = static_cast<double>(working.width) / gray.cols;
      factor_y = static_cast<double>(working.height) / gray.rows;
    }
    cv::Ptr<cv::SIFT> sift =
        cv::SIFT::create(options.max_features, options.octave_layers, options.contrast_threshold,
                         options.edge_threshold, options.sigma, CV_8U);
    std::vector<cv::KeyPoint> keypoints;
    cv::Mat descriptors;
    sift->detectAndCompute(input, cv::noArray(), keypoints, descriptors);
    out.points.reserve(keypoints.size());
    out.scales.reserve(keypoints.size());
    out.responses.reserve(keypoints.size());
    out.max_view_keypoints = options.max_view_keypoints;
    for (const auto& k : keypoints) {
      // OpenCV's SIFT doubles the image internally (first octave -1, bilinear resize) and halves
      // the positions it finds there, which shifts every keypoint by +0.25 px: undo it
      // (features_test KeypointsAreUnbiasedInPixelCentreCoordinates measures 2b = 0.50 px).
      constexpr double kSiftUpscaleBiasPx = 0.25;
      const double x_in = k.pt.x - kSiftUpscaleBiasPx;
      const double y_in = k.pt.y - kSiftUpscaleBiasPx;
      // Pixel centres: x_in = (x_orig + 0.5) * factor - 0.5 for cv::resize.
      out.points.emplace_back((x_in + 0.5) / factor - 0.5, (y_in + 0.5) / factor_y - 0.5);
      out.scales.push_back(static_cast<float>(k.size / factor));
      out.responses.push_back(k.response);
    }
    if (descriptors.empty()) descriptors = cv::Mat(0, kDescriptorSize, CV_8U);
    if (descriptors.type() != CV_8U) descriptors.convertTo(descriptors, CV_8U);
    out.descriptors = descriptors;
  } catch (const cv::Exception& e) {
    return Internal(std::string("SIFT extraction failed: ") + e.what());
  }
  return out;
}

std::vector<int> KeypointsInPolygon(const FeatureSet& features, const Polygon& polygon) {
  std::vector<int> indices;
  if (polygon.size() < 3) return indices;
  const cv::Rect2d box = BoundingBox(polygon);
  for (int i = 0; i < features.size(); ++i) {
    const cv::Point2d& p = features.points[i];
    if (p.x < box.x || p.y < box.y || p.x > box.x + box.width || p.y > box.y + box.height) {
      continue;
    }
    if (PointInPolygon(polygon, p)) indices.push_back(i);
  }
  const size_t cap = static_cast<size_t>(std::max(0, features.max_view_keypoints));
  if (cap > 0 && indices.size() > cap &&
      features.responses.size() == static_cast<size_t>(features.size())) {
    // The strongest `cap`, ties broken by index (deterministic), returned in index order.
    std::nth_element(indices.begin(), indices.begin() + static_cast<std::ptrdiff_t>(cap),
                     indices.end(), [&](int a, int b) {
                       const float ra = features.responses[static_cast<size_t>(a)];
                       const float rb = features.responses[static_cast<size_t>(b)];
                       return ra != rb ? ra > rb : a < b;
                     });
    indices.resize(cap);
    std::sort(indices.begin(), indices.end());
  } else if (cap > 0 && indices.size() > cap) {
    indices.resize(cap);
  }
  return indices;
}

FeatureSet SelectFeatures(const FeatureSet& features, const std::vector<int>& indices) {
  FeatureSet out;
  out.image_width = features.image_width;
  out.image_height = features.image_height;
  out.max_view_keypoints = features.max_view_keypoints;
  const bool with_responses = features.responses.size() == features.points.size();
  if (with_responses) out.responses.reserve(indices.size());
  out.points.reserve(indices.size());
  out.scales.reserve(indices.size());
  out.descriptors = cv::Mat(static_cast<int>(indices.size()), kDescriptorSize, CV_8U);
  for (size_t r = 0; r < indices.size(); ++r) {
    const int i = indices[r];
    out.points.push_back(features.points[i]);
    out.scales.push_back(features.scales.empty() ? 0.f : features.scales[i]);
    if (with_responses) out.responses.push_back(features.responses[i]);
    features.descriptors.row(i).copyTo(out.descriptors.row(static_cast<int>(r)));
  }
  return out;
}

std::vector<bool> SeenAtTheSamePlace(const FeatureSet& current, const std::vector<int>& candidates,
                                     const FeatureSet& earlier, double radius_px) {
  constexpr double kMaxSizeRatio = 1.25;
  constexpr double kMinSimilarity = 0.9;
  std::vector<bool> seen(candidates.size(), false);
  if (earlier.size() == 0 || current.size() == 0 || !(radius_px >= 0.1) ||
      !std::isfinite(radius_px)) {
    return seen;
  }
  CV_Assert(current.descriptors.type() == CV_8U && current.descriptors.cols == kDescriptorSize &&
            current.descriptors.rows == current.size());
  CV_Assert(earlier.descriptors.type() == CV_8U && earlier.descriptors.cols == kDescriptorSize &&
            earlier.descriptors.rows == earlier.size());
  // The earlier keypoints by grid cell of side radius_px: a neighbour is in the 3 x 3 cells.
  const auto cell_of = [&](const cv::Point2d& p) {
    return std::make_pair(static_cast<int64_t>(std::floor(p.x / radius_px)),
                          static_cast<int64_t>(std::floor(p.y / radius_px)));
  };
  std::vector<std::pair<std::pair<int64_t, int64_t>, int>> cells;
  cells.reserve(static_cast<size_t>(earlier.size()));
  for (int j = 0; j < earlier.size(); ++j) cells.emplace_back(cell_of(earlier.points[j]), j);
  std::sort(cells.begin(), cells.end());
  const auto norm = [](const cv::Mat& d, int row) {
    const uint8_t* p = d.ptr<uint8_t>(row);
    int64_t s = 0;
    for (int k = 0; k < kDescriptorSize; ++k) s += int64_t{p[k]} * p[k];
    return std::sqrt(static_cast<double>(s));
  };
  for (size_t c = 0; c < candidates.size(); ++c) {
    const int i = candidates[c];
    if (i < 0 || i >= current.size()) continue;
    const cv::Point2d& p = current.points[i];
    const float size = current.scales.size() == current.points.size() ? current.scales[i] : 0.f;
    const auto [cx, cy] = cell_of(p);
    const uint8_t* a = current.descriptors.ptr<uint8_t>(i);
    const double na = norm(current.descriptors, i);
    for (int64_t dx = -1; dx <= 1 && !seen[c]; ++dx) {
      for (int64_t dy = -1; dy <= 1 && !seen[c]; ++dy) {
        const std::pair<int64_t, int64_t> key{cx + dx, cy + dy};
        auto it = std::lower_bound(cells.begin(), cells.end(), std::make_pair(key, -1));
        for (; it != cells.end() && it->first == key && !seen[c]; ++it) {
          const int j = it->second;
          const cv::Point2d& q = earlier.points[j];
          if (std::hypot(p.x - q.x, p.y - q.y) > radius_px) continue;
          const float other =
              earlier.scales.size() == earlier.points.size() ? earlier.scales[j] : 0.f;
          if (size > 0.f && other > 0.f &&
              std::max(size, other) > kMaxSizeRatio * std::min(size, other)) {
            continue;
          }
          const uint8_t* b = earlier.descriptors.ptr<uint8_t>(j);
          int64_t dot = 0;
          for (int k = 0; k < kDescriptorSize; ++k) dot += int64_t{a[k]} * b[k];
          const double nb = norm(earlier.descriptors, j);
          if (na > 0.0 && nb > 0.0 && dot / (na * nb) >= kMinSimilarity) seen[c] = true;
        }
      }
    }
  }
  return seen;
}

cv::Mat NormalizeDescriptors(const cv::Mat& descriptors_u8) {
  cv::Mat out;
  descriptors_u8.convertTo(out, CV_32F);
  for (int r = 0; r < out.rows; ++r) {
    float* row = out.ptr<float>(r);
    double sum = 0;
    for (int c = 0; c < out.cols; ++c) sum += static_cast<double>(row[c]) * row[c];
    if (sum > 0) {
      const float inv = static_cast<float>(1.0 / std::sqrt(sum));
      for (int c = 0; c < out.cols; ++c) row[c] *= inv;
    }
  }
  return out;
}

StatusOr<cv::Mat> DecodeImage(const std::string& bytes) {
  if (bytes.empty()) return InvalidArgument("image is empty (0 bytes)");
  try {
    cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8U,
                   const_cast<char*>(bytes.data()));  // imdecode only reads
    cv::Mat image = cv::imdecode(buffer, cv::IMREAD_COLOR);
    if (image.empty()) {
      return InvalidArgument("image of " + std::to_string(bytes.size()) +
                             " bytes could not be decoded (not a JPEG/PNG/... image)");
    }
    return image;
  } catch (const cv::Exception& e) {
    return InvalidArgument(std::string("image could not be decoded: ") + e.what());
  }
}

}  // namespace reacq
