// reacq-make-warps: writes perspective-warped copies of an image, as a robot would see a scene
// from a few nearby places (closer, rotated, at an angle). Used by scripts/demo.sh and the
// end-to-end tests to make frames from one sample image. Not installed.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

namespace {

void Usage() {
  std::fprintf(
      stderr,
      "Usage: reacq-make-warps IMAGE OUT_DIR [COUNT]\n\n"
      "Writes OUT_DIR/warp_01.png ... warp_COUNT.png (default 4): IMAGE zoomed in step by\n"
      "step (up to 1.6x) about its centre, rotated a few degrees and seen at an angle,\n"
      "each the size of IMAGE. Deterministic.\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && (std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h")) {
    Usage();
    return 0;
  }
  if (argc < 3 || argc > 4) {
    Usage();
    return 2;
  }
  const std::string in = argv[1];
  const std::string out_dir = argv[2];
  const int count = argc == 4 ? std::atoi(argv[3]) : 4;
  if (count < 1 || count > 99) {
    std::fprintf(stderr, "reacq-make-warps: COUNT must be 1..99\n");
    return 2;
  }
  const cv::Mat image = cv::imread(in, cv::IMREAD_COLOR);
  if (image.empty()) {
    std::fprintf(stderr, "reacq-make-warps: cannot read %s\n", in.c_str());
    return 1;
  }
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  const double w = image.cols, h = image.rows;
  const cv::Point2f centre(static_cast<float>(w / 2), static_cast<float>(h / 2));
  for (int i = 1; i <= count; ++i) {
    const double t = count == 1 ? 1.0 : static_cast<double>(i - 1) / (count - 1);
    const double scale = 1.1 + 0.5 * t;  // closer and closer
    const double angle_deg = (i % 2 == 0 ? 1 : -1) * (3.0 + 4.0 * t);
    const double tilt = 0.06 * t * w;  // one side nearer than the other
    // Similarity about the centre, then a mild keystone.
    cv::Mat a = cv::getRotationMatrix2D(centre, angle_deg, scale);
    std::vector<cv::Point2f> src = {{0, 0},
                                    {static_cast<float>(w), 0},
                                    {static_cast<float>(w), static_cast<float>(h)},
                                    {0, static_cast<float>(h)}};
    std::vector<cv::Point2f> dst;
    cv::transform(src, dst, a);
    dst[1].y += static_cast<float>(tilt * 0.5);
    dst[2].y -= static_cast<float>(tilt * 0.5);
    const cv::Mat homography = cv::getPerspectiveTransform(src, dst);
    cv::Mat warped;
    cv::warpPerspective(image, warped, homography, image.size(), cv::INTER_LINEAR,
                        cv::BORDER_REFLECT);
    char name[32];
    std::snprintf(name, sizeof name, "warp_%02d.png", i);
    const std::string path = (std::filesystem::path(out_dir) / name).string();
    if (!cv::imwrite(path, warped)) {
      std::fprintf(stderr, "reacq-make-warps: cannot write %s\n", path.c_str());
      return 1;
    }
    std::printf("%s\n", path.c_str());
  }
  return 0;
}
