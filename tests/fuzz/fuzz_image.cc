// libFuzzer harness: the encoded-image header reader and the decode path (only JPEG and PNG,
// header checked against the limits before decoding, decoded size checked against the header).
#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "server/convert.h"

using namespace reacq;
using namespace reacq::server;

// spdlog logs refusals: quiet for speed.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  spdlog::set_level(spdlog::level::off);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  StatusOr<ImageHeader> header = ReadImageHeader(bytes);
  const FrameLimits limits{512, 512};
  StatusOr<cv::Mat> image = DecodeEncodedImage(bytes, limits, "image");
  if (image.ok()) {
    // Decoded only what the header announced, within the limits.
    if (!header.ok() || image->cols != header->width || image->rows != header->height ||
        image->cols > limits.max_width_px || image->rows > limits.max_height_px) {
      __builtin_trap();
    }
  }
  return 0;
}
