// A real image sequence in the shared layout (data/README.md): frames/000001.jpg ...,
// groundtruth.txt (x,y,w,h or nan per frame), optional groundtruth_polygon.txt, teach.txt.
// Loading validates everything that can be checked without decoding every frame, and every
// error names the file (and the line) at fault.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/common/status.h"
#include "tests/eval/metrics.h"

namespace reacq::eval {

struct Sequence {
  std::string name;  // the folder's name, e.g. "tld_car"
  std::string dir;
  std::vector<std::string> frame_paths;            // [i] is frame i + 1
  std::vector<std::optional<Box>> truth;           // per frame; nullopt where absent
  std::vector<std::vector<Point>> truth_polygons;  // per frame when the polygon file exists
                                                   // (empty where absent), else empty
  int teach_frame = 1;                             // 1-based
  std::vector<Point> teach_polygon;

  int num_frames() const { return static_cast<int>(frame_paths.size()); }
  Box teach_box() const { return BoundingBoxOf(teach_polygon); }
};

// Errors: NOT_FOUND (missing folder, file or frame, naming it), INVALID_ARGUMENT (a malformed
// line, "path:line: ..."; ground truth whose line count does not match the frames).
StatusOr<Sequence> LoadSequence(const std::string& dir);

// Decodes frame `frame` (1-based) as BGR; INVALID_ARGUMENT naming the file when unreadable.
StatusOr<cv::Mat> ReadFrame(const Sequence& sequence, int frame);

// Sequences carry no capture times: frame `frame`'s time on a nominal 30 fps clock (frame 1 at
// 0), so that timestamps increase and consecutive frames are 33 ms apart.
int64_t NominalTimestampNs(int frame);

// The frames detection runs on: teach + stride, teach + 2 stride, ... up to the last frame, or
// to frame `max_frames` when > 0 (the teach frame itself is not evaluated).
std::vector<int> EvaluatedFrames(const Sequence& sequence, int stride, int max_frames);

// Command-line sequence arguments: a folder holding teach.txt is a sequence; a folder without
// one but with sequence sub-folders (e.g. shared/data/sequences) stands for all of them, sorted.
StatusOr<std::vector<std::string>> ExpandSequenceDirs(const std::vector<std::string>& args);

}  // namespace reacq::eval
