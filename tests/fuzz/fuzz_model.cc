// libFuzzer harness: model and view deserialisation (the "RQOB" blobs of core/model, what the
// memory store keeps and what a corrupt database row could hold); a blob that deserialises
// must serialise back to a blob that deserialises to the same bytes again. Also the stores'
// point blobs (server/store/point_blob.h: polygons and keypoint positions of SQLite rows).
#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "core/model/model.h"
#include "server/store/point_blob.h"

using namespace reacq;

// spdlog logs refusals: quiet for speed.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  spdlog::set_level(spdlog::level::off);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  StatusOr<Object> object = DeserializeObject(bytes);
  if (object.ok()) {
    const std::string again = SerializeObject(*object);
    StatusOr<Object> round = DeserializeObject(again);
    if (!round.ok() || SerializeObject(*round) != again) __builtin_trap();
  }
  StatusOr<View> view = DeserializeView(bytes);
  if (view.ok()) {
    const std::string again = SerializeView(*view);
    StatusOr<View> round = DeserializeView(again);
    if (!round.ok() || SerializeView(*round) != again) __builtin_trap();
  }
  StatusOr<std::vector<cv::Point2d>> points = point_blob::DecodePoints(bytes, "fuzz");
  if (points.ok() != (size % 16 == 0)) __builtin_trap();
  if (points.ok() && point_blob::EncodePoints(*points) != bytes) __builtin_trap();
  return 0;
}
