// libFuzzer harness: gesture polygons, from the wire (v1::Polygon -> PolygonFromProto) and as
// raw coordinates, validated against an image (ValidateGesture) and, when valid, measured.
#include <google/protobuf/stubs/logging.h>
#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "core/geometry/polygon.h"
#include "server/convert.h"

using namespace reacq;

// Protobuf logs every invalid UTF-8 string it parses, spdlog every refusal: quiet for speed.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);
  spdlog::set_level(spdlog::level::off);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 5) return 0;
  const int width = 1 + data[0] * 8;
  const int height = 1 + data[1] * 8;
  Polygon polygon;
  if (data[2] & 1) {  // a serialized v1::Polygon
    v1::Polygon wire;
    if (!wire.ParseFromArray(data + 3, static_cast<int>(size - 3))) return 0;
    StatusOr<Polygon> p = server::PolygonFromProto(wire, "gesture");
    if (!p.ok()) return 0;
    polygon = *p;
  } else {  // raw float64 (x, y) pairs
    for (size_t i = 3; i + 16 <= size && polygon.size() < 2048; i += 16) {
      double x, y;
      std::memcpy(&x, data + i, 8);
      std::memcpy(&y, data + i + 8, 8);
      polygon.emplace_back(x, y);
    }
  }
  if (!ValidateGesture(polygon, width, height).ok()) return 0;
  const double area = Area(polygon);
  if (!(area > 0)) __builtin_trap();  // a valid gesture encloses an area
  (void)Centroid(polygon);
  const cv::Rect2d box = BoundingBox(polygon);
  (void)PointInPolygon(polygon, {box.x + box.width / 2, box.y + box.height / 2});
  return 0;
}
