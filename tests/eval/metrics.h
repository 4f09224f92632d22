// Detection metrics of reacq-eval (issue 3; data/README.md "Protocol"): box IoU, matching of a
// frame's detections to its ground truth (PASCAL, IoU >= 0.5), and the counts and rates of a
// sequence: TP, FP, truth, precision, recall, F1, centre-in-box recall, mean IoU of the true
// positives, recall by scale-change bin, false positives on frames where the object is absent.
//
// Deliberately independent of core/ (no core geometry code): the measuring stick must not share
// code with what it measures.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace reacq::eval {

// Axis-aligned box, px, top-left origin (the ground-truth convention: x, y, w, h).
struct Box {
  double x = 0, y = 0, w = 0, h = 0;
  double area() const { return w > 0 && h > 0 ? w * h : 0.0; }
  double centre_x() const { return x + 0.5 * w; }
  double centre_y() const { return y + 0.5 * h; }
  bool Contains(double px, double py) const {
    return px >= x && px <= x + w && py >= y && py <= y + h;
  }
};

struct Point {
  double x = 0, y = 0;
};

// Axis-aligned bounding box of points (empty input: a zero box at the origin).
Box BoundingBoxOf(const std::vector<Point>& points);

// Intersection over union; 0 when either box is empty.
double BoxIoU(const Box& a, const Box& b);

// Linear size sqrt(w * h), px.
double LinearSize(const Box& box);

// Scale-change bins of the ground-truth linear size relative to the teach box's:
// [0, 0.5), [0.5, 0.8), [0.8, 1.25), [1.25, 2), [2, inf). Edges belong to the upper bin.
constexpr int kNumScaleBins = 5;
constexpr std::array<double, kNumScaleBins - 1> kScaleBinEdges = {0.5, 0.8, 1.25, 2.0};
int ScaleBin(double relative_scale);
const char* ScaleBinLabel(int bin);  // "<0.5", "0.5-0.8", "0.8-1.25", "1.25-2", ">2"

constexpr double kMinIoU = 0.5;  // PASCAL

struct ScoredBox {
  Box box;
  double confidence = 0.0;
};

// Matching of one frame: detections, most confident first (ties: input order), each take the
// unmatched truth they overlap most when that IoU >= min_iou (a true positive); every other
// detection is a false positive.
struct FrameMatch {
  std::vector<int> truth_of_detection;   // per detection: index of the matched truth, or -1
  std::vector<double> iou_of_detection;  // per detection: IoU with its matched truth, or the
                                         // best IoU with any truth when unmatched (0 if none)
  std::vector<bool> truth_matched;       // per truth
  std::vector<bool> truth_centre_hit;    // per truth: some detection's centre is in the box
  int num_tp = 0;
  int num_fp = 0;
};
FrameMatch MatchFrame(const std::vector<ScoredBox>& detections, const std::vector<Box>& truths,
                      double min_iou = kMinIoU);

// What happened on one evaluated frame, for the report's strip of annotated frames.
enum class FrameOutcome {
  kHit,            // the object is visible and was found (and nothing else was reported)
  kMiss,           // visible, no detection at all
  kWrongPlace,     // visible, detections but none overlapping it enough (FP + miss)
  kHitAndFalse,    // visible, found, plus another (false) detection
  kFalseOnAbsent,  // absent, something was reported
  kCorrectReject,  // absent, nothing reported
};
const char* FrameOutcomeName(
    FrameOutcome outcome);  // "TP", "miss", "FP", "TP+FP", "FP (absent)", "absent"

// Counts of a sequence or an aggregate; Add() sums.
struct Counts {
  int64_t frames = 0;  // evaluated frames
  int64_t truth = 0;   // frames (instances) where the object is visible
  int64_t tp = 0;
  int64_t fp = 0;
  int64_t centre_hits = 0;  // truths with a detection centre inside the box
  double tp_iou_sum = 0.0;
  int64_t absent_frames = 0;  // evaluated frames where the object is absent
  int64_t fp_on_absent = 0;   // detections reported on those frames
  std::array<int64_t, kNumScaleBins> bin_truth{};
  std::array<int64_t, kNumScaleBins> bin_tp{};

  void Add(const Counts& other);
};

// Matches one frame (truth: the ground-truth box, or none when absent), adds it to `counts` and
// returns the frame's outcome. `teach_size_px` is LinearSize of the teach box.
FrameOutcome AccumulateFrame(const std::vector<ScoredBox>& detections,
                             const std::optional<Box>& truth, double teach_size_px, Counts* counts);

// Rates of counts; NaN where undefined (precision with no detection, recall with no truth,
// mean IoU with no TP, F1 when there is neither truth nor detection).
struct Rates {
  double precision = 0, recall = 0, f1 = 0, centre_recall = 0, mean_iou = 0;
  std::array<double, kNumScaleBins> bin_recall{};
};
Rates ComputeRates(const Counts& counts);

}  // namespace reacq::eval
