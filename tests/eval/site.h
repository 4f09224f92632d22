// The site protocol (reacq-eval --site, issue 11): every listed sequence's object taught into ONE
// engine, with N distractor objects cut reproducibly from pool images that are never streamed;
// then each sequence streamed in turn, as its own camera, against the database as the earlier
// sequences left it (views added by augmentation stay, as on a robot). Each sequence's own
// object is scored exactly as in the one-object protocol; detections of any other object on its
// frames are cross-detections, false by construction.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "tests/eval/methods.h"
#include "tests/eval/run.h"
#include "tests/eval/sequence.h"

namespace reacq::eval {

struct SiteOptions {
  int distractors = 100;
  uint64_t seed = 1;
  // Pool images, already expanded (ExpandDistractorPool).
  std::vector<std::string> pool_images;
};

// What the site's database held and how it was built, for summary.json and the report.
struct SiteStats {
  int objects = 0;               // sequences' objects taught + distractors
  int sequence_objects = 0;      // of the listed sequences (a refused teach is not counted)
  int distractors = 0;           // distractors taught
  int distractor_draws = 0;      // rectangles drawn (refused ones: too few keypoints)
  int pool_images = 0;           // pool images after the exclusion below
  // Pool images on which the engine found one of the sequences' objects (the same scene, e.g.
  // an image of the same poster): left out, so that a cross-detection is false by construction.
  std::vector<std::string> excluded_pool_images;
  int64_t views_at_start = 0;    // views in the database before the first sequence is streamed
  int64_t views_at_end = 0;
  int64_t keypoints_at_start = 0;
  double build_s = 0.0;          // teaching everything, the pool check included
};

struct SiteRun {
  std::vector<SequenceRun> runs;  // one per sequence, in the order given; method "<label>@site"
  SiteStats stats;
  std::string error;              // the site could not be built (e.g. the pool is too small)
};

// The label of a method's site runs.
std::string SiteLabel(const std::string& method_label);

// Pool entries: a sequence folder (every 10th frame of frames/), a folder of images (*.jpg,
// *.jpeg, *.png, recursively, sorted) or an image file. A pool sequence that is also streamed is
// refused (INVALID_ARGUMENT): its scene would make cross-detections true ones.
StatusOr<std::vector<std::string>> ExpandDistractorPool(const std::vector<std::string>& entries,
                                                        const std::vector<Sequence>& streamed);

// The default pool when --distractor-pool is not given: Debian's opencv-doc sample images
// (scripts/install-deps.sh --site-pool), or empty when they are not installed.
std::string DefaultDistractorPool();

// `on_frame` after each streamed frame; `on_status` with a line of progress while the database
// is built (distractors taught so far).
SiteRun RunSite(const std::vector<Sequence>& sequences, const MethodSpec& method, int stride,
                int max_frames, const SiteOptions& options,
                const std::function<void()>& on_frame = {},
                const std::function<void(const std::string&)>& on_status = {},
                const std::atomic<bool>* cancel = nullptr);

}  // namespace reacq::eval
