// reacq-detect-image: the engine without a server. Teaches one object from a gesture on an
// image, then detects it in further images, printing each detection and writing annotated PNGs.
//   reacq-detect-image --teach box.png --polygon "x,y x,y x,y ..." [--name box] [--out DIR] IMAGE...
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <spdlog/cfg/env.h>
#include <spdlog/spdlog.h>

#include "core/engine/reacquirer.h"
#include "core/viz/annotate.h"

namespace {

void Usage() {
  std::cout <<
      "usage: reacq-detect-image --teach IMAGE --polygon \"x1,y1 x2,y2 x3,y3 ...\" [--name NAME]\n"
      "                          [--out DIR] [--preset default|paper] [--<option> VALUE] IMAGE...\n"
      "Teaches NAME (default 'object') from the polygon on the teach image, then detects it in\n"
      "each IMAGE in order (models grow as they would on a stream). Prints one line per image and\n"
      "writes DIR/<image>.annotated.png (default DIR: current directory).\n";
}

bool ParsePolygon(const std::string& text, reacq::Polygon* out) {
  std::istringstream in(text);
  std::string pair;
  while (in >> pair) {
    const size_t comma = pair.find(',');
    if (comma == std::string::npos) return false;
    try {
      out->emplace_back(std::stod(pair.substr(0, comma)), std::stod(pair.substr(comma + 1)));
    } catch (...) {
      return false;
    }
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  spdlog::set_level(spdlog::level::warn);
  spdlog::cfg::load_env_levels();  // SPDLOG_LEVEL=info shows teach/augmentation decisions
  std::string teach, polygon_text, name = "object", out_dir = ".", preset = "default";
  std::vector<std::pair<std::string, std::string>> overrides;
  std::vector<std::string> images;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::cerr << "error: " << a << " needs a value\n";
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "-h" || a == "--help") {
      Usage();
      return 0;
    } else if (a == "--teach") {
      teach = next();
    } else if (a == "--polygon") {
      polygon_text = next();
    } else if (a == "--name") {
      name = next();
    } else if (a == "--out") {
      out_dir = next();
    } else if (a == "--preset") {
      preset = next();
    } else if (a.rfind("--", 0) == 0) {
      overrides.emplace_back(a.substr(2), next());
    } else {
      images.push_back(a);
    }
  }
  if (teach.empty() || polygon_text.empty() || images.empty()) {
    Usage();
    return 2;
  }
  reacq::Polygon polygon;
  if (!ParsePolygon(polygon_text, &polygon)) {
    std::cerr << "error: --polygon must be space-separated x,y pairs, got '" << polygon_text << "'\n";
    return 2;
  }
  reacq::StatusOr<reacq::EngineOptions> options = reacq::PresetOptions(preset);
  if (!options.ok()) {
    std::cerr << "error: " << options.status().message() << "\n";
    return 2;
  }
  for (const auto& [k, v] : overrides) {
    reacq::Status s = reacq::SetOption(&*options, k, v);
    if (!s.ok()) {
      std::cerr << "error: " << s.message() << "\n";
      return 2;
    }
  }
  auto engine = reacq::Reacquirer::Create(*options);
  if (!engine.ok()) {
    std::cerr << "error: " << engine.status().message() << "\n";
    return 2;
  }
  reacq::Frame teach_frame;
  teach_frame.image = cv::imread(teach, cv::IMREAD_COLOR);
  if (teach_frame.image.empty()) {
    std::cerr << "error: cannot read image " << teach << "\n";
    return 1;
  }
  auto taught = (*engine)->Teach(teach_frame, polygon, name);
  if (!taught.ok()) {
    std::cerr << "error: teach failed: " << taught.status().message() << "\n";
    return 1;
  }
  std::printf("taught '%s' (object %lld) from %s: %d keypoints\n", taught->name.c_str(),
              static_cast<long long>(taught->object_id), teach.c_str(), taught->num_keypoints);
  std::filesystem::create_directories(out_dir);
  int found = 0;
  for (size_t k = 0; k < images.size(); ++k) {
    reacq::Frame frame;
    frame.image = cv::imread(images[k], cv::IMREAD_COLOR);
    frame.timestamp_ns = static_cast<int64_t>(k + 1) * 500'000'000;
    if (frame.image.empty()) {
      std::cerr << "error: cannot read image " << images[k] << "\n";
      return 1;
    }
    auto result = (*engine)->Detect(frame);
    if (!result.ok()) {
      std::cerr << "error: detect failed on " << images[k] << ": " << result.status().message() << "\n";
      return 1;
    }
    cv::Mat canvas = reacq::ToBgr(frame.image);
    std::printf("%s: %zu detection(s)\n", images[k].c_str(), result->detections.size());
    for (const reacq::Detection& d : result->detections) {
      ++found;
      std::printf("  %s  confidence %.3f  inliers %d/%d  view %lld  polygon", d.name.c_str(),
                  d.confidence, d.num_inliers, d.num_matches, static_cast<long long>(d.view_id));
      for (const auto& p : d.polygon) std::printf(" %.1f,%.1f", p.x, p.y);
      std::printf("\n");
      char label[256];
      std::snprintf(label, sizeof(label), "%s %.2f", d.name.c_str(), d.confidence);
      reacq::DrawLabelledPolygon(&canvas, d.polygon, label, reacq::ColorForId(d.object_id));
    }
    const std::string out = (std::filesystem::path(out_dir) /
                             (std::filesystem::path(images[k]).stem().string() + ".annotated.png"))
                                .string();
    cv::imwrite(out, canvas);
    std::printf("  wrote %s\n", out.c_str());
  }
  return found > 0 ? 0 : 3;
}
