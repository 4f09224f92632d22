// The stores' column blobs of points (polygons, keypoint positions): little-endian float64
// (x, y) pairs. Shared by the SQLite and PostgreSQL stores, which store last-seen polygons (and
// SQLite its view columns) in this one format.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/common/status.h"

namespace reacq::point_blob {

inline void PutF64(std::string* out, double v) {
  uint64_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>((bits >> (8 * i)) & 0xff));
}

inline double GetF64(const char* p) {
  uint64_t bits = 0;
  for (int i = 0; i < 8; ++i)
    bits |= static_cast<uint64_t>(static_cast<unsigned char>(p[i])) << (8 * i);
  double v;
  std::memcpy(&v, &bits, sizeof v);
  return v;
}

inline std::string EncodePoints(const std::vector<cv::Point2d>& points) {
  std::string out;
  out.reserve(points.size() * 16);
  for (const cv::Point2d& p : points) {
    PutF64(&out, p.x);
    PutF64(&out, p.y);
  }
  return out;
}

// DATA_LOSS naming `what` when the blob is not a whole number of pairs.
inline StatusOr<std::vector<cv::Point2d>> DecodePoints(const std::string& blob,
                                                       const std::string& what) {
  if (blob.size() % 16 != 0) {
    return DataLoss(what + ": blob of " + std::to_string(blob.size()) +
                    " bytes is not a list of (x, y) float64 pairs");
  }
  std::vector<cv::Point2d> points(blob.size() / 16);
  for (size_t i = 0; i < points.size(); ++i) {
    points[i] = {GetF64(blob.data() + 16 * i), GetF64(blob.data() + 16 * i + 8)};
  }
  return points;
}

}  // namespace reacq::point_blob
