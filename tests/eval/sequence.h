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
  // A protocol variant (ProtocolVariants) is a sequence of its own, its frames renumbered from
  // its start: `base` is the sequence it was made from (= name for a loaded one), `variant` its
  // tag ("" for the sequence itself, "f2", "b1", "sre-l", ...) and source_frames[i] the loaded
  // sequence's frame that is its frame i + 1 (empty for a loaded sequence).
  std::string base;
  std::string variant;
  std::vector<int> source_frames;
  // Frames are resized by this factor when read (ScaledSequence); truth and teach are in the
  // resized frame's pixels.
  double frame_scale = 1.0;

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

// The robustness protocols' variants of a loaded sequence, the sequence itself first:
// - TRE (`tre` >= 2): teaching at `tre` starts spread over the sequence, from the ground truth
//   there, and running forward to its end: starts k = 1..tre-1 at the first frame with truth at
//   or after frame round(k N / tre) + 1 (after the teach frame), tags "f2".."f<tre>"; start 1 is
//   the sequence itself (teach.txt).
// - `reverse`: the sequence played backward, from its last frame with truth, and (with TRE) at
//   the same spread of starts over the reversed order: tags "b1".."b<tre>".
// - SRE (`sre`): the sequence's own teach gesture shifted by 10% of its size left, right, up and
//   down, and scaled 0.9 and 1.1 about its centroid, clipped to the frame (`frame_size`): tags
//   "sre-l", "sre-r", "sre-u", "sre-d", "sre-0.9", "sre-1.1".
// A variant is named "<base>~<tag>". Starts with no truth are left out.
std::vector<Sequence> ProtocolVariants(const Sequence& sequence, int tre, bool reverse, bool sre,
                                       const cv::Size& frame_size);

// The sequence with its frames resized by `factor` when read (ReadFrame, area interpolation),
// its truth and teach gesture scaled with them: a loaded sequence of its own, named
// "<name>@x<factor>" (e.g. tld_car@x0.5), on which the protocols' variants are made as on any.
Sequence ScaledSequence(const Sequence& sequence, double factor);

// Command-line sequence arguments: a folder holding teach.txt is a sequence; a folder without
// one but with sequence sub-folders (e.g. shared/data/sequences) stands for all of them, sorted.
StatusOr<std::vector<std::string>> ExpandSequenceDirs(const std::vector<std::string>& args);

}  // namespace reacq::eval
