#include "tests/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace reacq::eval {

Box BoundingBoxOf(const std::vector<Point>& points) {
  if (points.empty()) return {};
  double min_x = points[0].x, max_x = points[0].x, min_y = points[0].y, max_y = points[0].y;
  for (const Point& p : points) {
    min_x = std::min(min_x, p.x);
    max_x = std::max(max_x, p.x);
    min_y = std::min(min_y, p.y);
    max_y = std::max(max_y, p.y);
  }
  return {min_x, min_y, max_x - min_x, max_y - min_y};
}

double BoxIoU(const Box& a, const Box& b) {
  const double area_a = a.area(), area_b = b.area();
  if (area_a <= 0 || area_b <= 0) return 0.0;
  const double ix = std::min(a.x + a.w, b.x + b.w) - std::max(a.x, b.x);
  const double iy = std::min(a.y + a.h, b.y + b.h) - std::max(a.y, b.y);
  if (ix <= 0 || iy <= 0) return 0.0;
  const double inter = ix * iy;
  return inter / (area_a + area_b - inter);
}

double LinearSize(const Box& box) { return std::sqrt(box.area()); }

int ScaleBin(double relative_scale) {
  int bin = 0;
  while (bin < kNumScaleBins - 1 && relative_scale >= kScaleBinEdges[bin]) ++bin;
  return bin;
}

const char* ScaleBinLabel(int bin) {
  static const char* const kLabels[kNumScaleBins] = {"<0.5", "0.5-0.8", "0.8-1.25", "1.25-2", ">2"};
  return bin >= 0 && bin < kNumScaleBins ? kLabels[bin] : "?";
}

FrameMatch MatchFrame(const std::vector<ScoredBox>& detections, const std::vector<Box>& truths,
                      double min_iou) {
  FrameMatch match;
  match.truth_of_detection.assign(detections.size(), -1);
  match.iou_of_detection.assign(detections.size(), 0.0);
  match.truth_matched.assign(truths.size(), false);
  match.truth_centre_hit.assign(truths.size(), false);

  std::vector<size_t> order(detections.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return detections[a].confidence > detections[b].confidence;
  });
  for (size_t d : order) {
    int best = -1;
    double best_iou = -1.0, best_any = 0.0;
    for (size_t t = 0; t < truths.size(); ++t) {
      const double iou = BoxIoU(detections[d].box, truths[t]);
      best_any = std::max(best_any, iou);
      if (match.truth_matched[t]) continue;
      if (iou >= min_iou && iou > best_iou) {
        best = static_cast<int>(t);
        best_iou = iou;
      }
    }
    if (best >= 0) {
      match.truth_matched[best] = true;
      match.truth_of_detection[d] = best;
      match.iou_of_detection[d] = best_iou;
      ++match.num_tp;
    } else {
      match.iou_of_detection[d] = best_any;
      ++match.num_fp;
    }
  }
  for (size_t t = 0; t < truths.size(); ++t) {
    for (const ScoredBox& d : detections) {
      if (truths[t].Contains(d.box.centre_x(), d.box.centre_y())) {
        match.truth_centre_hit[t] = true;
        break;
      }
    }
  }
  return match;
}

const char* FrameOutcomeName(FrameOutcome outcome) {
  switch (outcome) {
    case FrameOutcome::kHit:
      return "TP";
    case FrameOutcome::kMiss:
      return "miss";
    case FrameOutcome::kWrongPlace:
      return "FP";
    case FrameOutcome::kHitAndFalse:
      return "TP+FP";
    case FrameOutcome::kFalseOnAbsent:
      return "FP (absent)";
    case FrameOutcome::kCorrectReject:
      return "absent";
  }
  return "?";
}

void Counts::Add(const Counts& other) {
  frames += other.frames;
  truth += other.truth;
  tp += other.tp;
  fp += other.fp;
  centre_hits += other.centre_hits;
  tp_iou_sum += other.tp_iou_sum;
  absent_frames += other.absent_frames;
  fp_on_absent += other.fp_on_absent;
  for (int b = 0; b < kNumScaleBins; ++b) {
    bin_truth[b] += other.bin_truth[b];
    bin_tp[b] += other.bin_tp[b];
  }
}

FrameOutcome AccumulateFrame(const std::vector<ScoredBox>& detections,
                             const std::optional<Box>& truth, double teach_size_px,
                             Counts* counts) {
  ++counts->frames;
  std::vector<Box> truths;
  if (truth) truths.push_back(*truth);
  const FrameMatch match = MatchFrame(detections, truths);
  counts->tp += match.num_tp;
  counts->fp += match.num_fp;
  for (size_t d = 0; d < detections.size(); ++d) {
    if (match.truth_of_detection[d] >= 0) counts->tp_iou_sum += match.iou_of_detection[d];
  }
  if (!truth) {
    ++counts->absent_frames;
    counts->fp_on_absent += static_cast<int64_t>(detections.size());
    return detections.empty() ? FrameOutcome::kCorrectReject : FrameOutcome::kFalseOnAbsent;
  }
  ++counts->truth;
  if (match.truth_centre_hit[0]) ++counts->centre_hits;
  const int bin = ScaleBin(teach_size_px > 0 ? LinearSize(*truth) / teach_size_px
                                             : std::numeric_limits<double>::quiet_NaN());
  ++counts->bin_truth[bin];
  if (match.truth_matched[0]) ++counts->bin_tp[bin];
  if (detections.empty()) return FrameOutcome::kMiss;
  if (!match.truth_matched[0]) return FrameOutcome::kWrongPlace;
  return match.num_fp > 0 ? FrameOutcome::kHitAndFalse : FrameOutcome::kHit;
}

Rates ComputeRates(const Counts& c) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto ratio = [nan](double num, double den) { return den > 0 ? num / den : nan; };
  Rates r;
  r.precision = ratio(static_cast<double>(c.tp), static_cast<double>(c.tp + c.fp));
  r.recall = ratio(static_cast<double>(c.tp), static_cast<double>(c.truth));
  // 2PR/(P+R) written with counts, so that it is 0 (not undefined) when nothing was reported.
  r.f1 = ratio(2.0 * c.tp, static_cast<double>(c.truth + c.tp + c.fp));
  r.centre_recall = ratio(static_cast<double>(c.centre_hits), static_cast<double>(c.truth));
  r.mean_iou = ratio(c.tp_iou_sum, static_cast<double>(c.tp));
  for (int b = 0; b < kNumScaleBins; ++b) {
    r.bin_recall[b] = ratio(static_cast<double>(c.bin_tp[b]), static_cast<double>(c.bin_truth[b]));
  }
  return r;
}

}  // namespace reacq::eval
