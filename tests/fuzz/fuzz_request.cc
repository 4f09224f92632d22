// libFuzzer harness: request conversion and validation (server/convert.h) on serialized
// TeachRequest, DetectRequest and Frame messages, as a client would send them. The first byte
// picks the message type. Limits are small so that a decodable image stays cheap.
#include <google/protobuf/stubs/logging.h>
#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "server/convert.h"

using namespace reacq;
using namespace reacq::server;

// Protobuf logs every invalid UTF-8 string it parses, spdlog every refusal: quiet for speed.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);
  spdlog::set_level(spdlog::level::off);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const std::string bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  const FrameLimits limits{256, 256};
  switch (data[0] % 3) {
    case 0: {
      v1::TeachRequest r;
      if (!r.ParseFromString(bytes)) return 0;
      (void)ValidateName(r.name(), "name");
      StatusOr<Polygon> gesture = PolygonFromProto(r.gesture(), "gesture");
      (void)CameraIdFromProto(r.frame_ref().camera_id(), "frame_ref.camera_id");
      if (r.has_frame()) {
        StatusOr<Frame> frame = FrameFromProto(r.frame(), limits, 1);
        if (frame.ok() && gesture.ok()) (void)ValidateGestureOnFrame(*gesture, *frame);
      }
      break;
    }
    case 1: {
      v1::DetectRequest r;
      if (!r.ParseFromString(bytes)) return 0;
      (void)FrameFromProto(r.frame(), limits, 1);
      break;
    }
    default: {
      v1::Frame f;
      if (!f.ParseFromString(bytes)) return 0;
      StatusOr<Frame> frame = FrameFromProto(f, limits, 1);
      if (frame.ok() && (frame->image.cols > limits.max_width_px ||
                         frame->image.rows > limits.max_height_px)) {
        __builtin_trap();  // an image over the limits got through
      }
      break;
    }
  }
  return 0;
}
