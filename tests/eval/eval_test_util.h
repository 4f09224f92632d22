// Test helpers of reacq-eval: small sequences written to a temporary folder.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

namespace reacq::eval::testing {

// A fresh temporary folder, removed on destruction.
class TempDir {
 public:
  TempDir() {
    static int counter = 0;
    path_ = std::filesystem::temp_directory_path() /
            ("reacq_eval_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string path() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

inline void WriteText(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

// A textured patch (blobs and lines, seeded) pasted on a plain noisy background at a known
// place per frame: frames/NNNNNN.jpg, groundtruth.txt, teach.txt. `boxes[i]` is frame i+1's
// box (x, y, w, h) or w <= 0 for absent.
// `seed` chooses the patch's texture (two sequences of one seed show the same object).
inline void WriteSequence(const std::string& dir, const std::vector<cv::Rect>& boxes,
                          cv::Size frame_size = cv::Size(320, 240), unsigned seed = 7) {
  std::filesystem::create_directories(dir + "/frames");
  std::mt19937 rng(seed);
  cv::setRNGSeed(static_cast<int>(seed));
  cv::Mat patch(120, 160, CV_8UC3);
  cv::randu(patch, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::GaussianBlur(patch, patch, cv::Size(0, 0), 2.0);
  for (int i = 0; i < 60; ++i) {
    cv::circle(patch, cv::Point(rng() % 160, rng() % 120), 3 + rng() % 10,
               cv::Scalar(rng() % 256, rng() % 256, rng() % 256), cv::FILLED);
    cv::line(patch, cv::Point(rng() % 160, rng() % 120), cv::Point(rng() % 160, rng() % 120),
             cv::Scalar(rng() % 256, rng() % 256, rng() % 256), 2);
  }
  std::string gt;
  for (size_t i = 0; i < boxes.size(); ++i) {
    cv::Mat frame(frame_size, CV_8UC3, cv::Scalar(110, 120, 130));
    cv::Mat noise(frame_size, CV_8UC3);
    cv::randn(noise, cv::Scalar::all(0), cv::Scalar::all(4));
    frame += noise;
    const cv::Rect& b = boxes[i];
    if (b.width > 0) {
      cv::Mat scaled;
      cv::resize(patch, scaled, b.size());
      scaled.copyTo(frame(b));
      gt += std::to_string(b.x) + "," + std::to_string(b.y) + "," + std::to_string(b.width) + "," +
            std::to_string(b.height) + "\n";
    } else {
      gt += "nan,nan,nan,nan\n";
    }
    char name[64];
    std::snprintf(name, sizeof(name), "/frames/%06zu.jpg", i + 1);
    cv::imwrite(dir + name, frame, {cv::IMWRITE_JPEG_QUALITY, 95});
  }
  WriteText(dir + "/groundtruth.txt", gt);
  const cv::Rect& t = boxes[0];
  WriteText(dir + "/teach.txt", "1 " + std::to_string(t.x) + " " + std::to_string(t.y) + " " +
                                    std::to_string(t.x + t.width) + " " + std::to_string(t.y) +
                                    " " + std::to_string(t.x + t.width) + " " +
                                    std::to_string(t.y + t.height) + " " + std::to_string(t.x) +
                                    " " + std::to_string(t.y + t.height) + "\n");
}

// A textured image of its own (blobs and lines on noise), for distractor pools.
inline cv::Mat TexturedImage(cv::Size size, unsigned seed) {
  std::mt19937 rng(seed);
  cv::Mat image(size, CV_8UC3);
  cv::setRNGSeed(static_cast<int>(seed));
  cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::GaussianBlur(image, image, cv::Size(0, 0), 2.0);
  for (int i = 0; i < size.area() / 300; ++i) {
    cv::circle(image, cv::Point(rng() % size.width, rng() % size.height), 3 + rng() % 10,
               cv::Scalar(rng() % 256, rng() % 256, rng() % 256), cv::FILLED);
    cv::line(image, cv::Point(rng() % size.width, rng() % size.height),
             cv::Point(rng() % size.width, rng() % size.height),
             cv::Scalar(rng() % 256, rng() % 256, rng() % 256), 2);
  }
  return image;
}

}  // namespace reacq::eval::testing
