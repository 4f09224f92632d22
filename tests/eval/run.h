// One evaluation run: a method on a sequence at a stride. Teaches from teach.txt on its frame,
// then calls the method on every evaluated frame in order, timing each call, and scores it.
#pragma once

#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "tests/eval/methods.h"
#include "tests/eval/metrics.h"
#include "tests/eval/sequence.h"

namespace reacq::eval {

struct FrameRecord {
  int frame = 0;  // 1-based
  std::vector<MethodDetection> detections;
  std::vector<ScoredBox> boxes;  // bounding boxes of the detections, same order
  FrameOutcome outcome = FrameOutcome::kCorrectReject;
  double best_iou = 0.0;  // of any detection with the truth (0 when none)
  double ms = 0.0;        // time of the method's call on this frame
  int num_views = -1;
  int num_frame_features = -1;
  double extract_ms = -1, match_ms = -1, track_ms = -1;
  std::vector<AddedView> views_added;
  std::vector<double> views_added_iou;  // box IoU of each added view's region with the truth
  int cross_detections = 0;   // site runs: detections of other objects on this frame
  std::vector<MethodDetection> cross;  // those detections (MethodDetection::object: whose)
  int overlaps_resolved = 0;  // detections the exclusivity rule dropped on this frame
  // The engine's track of the sequence's object ended on this frame: the check or rule that ended
  // it (TrackEnd::check; frames.csv's track_end). Empty otherwise.
  std::string track_end;
  // Its track's state after the frame: confirmed, coasting or lost (frames.csv's track_state);
  // empty without a track.
  std::string track_state;
};

// Sources of the engine's results and the views it added, with the drift check: a view added
// from a region whose box overlaps the ground truth by IoU < 0.5 (or on an absent frame) is a
// view of something else.
struct SourceCounts {
  int64_t reacquired_tp = 0, reacquired_fp = 0;
  int64_t tracked_tp = 0, tracked_fp = 0;
  int64_t bridged_tp = 0, bridged_fp = 0;  // of the tracked ones, those the bridge reported
  int64_t views_added = 0, views_added_guided = 0;
  int64_t views_added_off = 0, views_added_off_guided = 0;  // IoU < 0.5 with the truth
  void Add(const SourceCounts& o) {
    reacquired_tp += o.reacquired_tp;
    reacquired_fp += o.reacquired_fp;
    tracked_tp += o.tracked_tp;
    tracked_fp += o.tracked_fp;
    bridged_tp += o.bridged_tp;
    bridged_fp += o.bridged_fp;
    views_added += o.views_added;
    views_added_guided += o.views_added_guided;
    views_added_off += o.views_added_off;
    views_added_off_guided += o.views_added_off_guided;
  }
};

struct SequenceRun {
  std::string sequence;  // name
  std::string method;    // label
  std::string kind;
  int stride = 1;
  std::vector<FrameRecord> frames;
  Counts counts;
  SourceCounts sources;
  int views_after_teach = -1;
  // Site runs (--site): detections of any object other than the sequence's own (false by
  // construction: those objects were never taught from this scene), and how often the
  // exclusivity rule dropped a detection because another object claimed the same region.
  int64_t cross_detections = 0;
  int64_t overlaps_resolved = 0;
  std::string teach_error;          // when Teach failed (the run then has no detections)
  std::vector<std::string> errors;  // detect errors, unreadable frames (the run stops there)
  int detect_errors = 0;
  double teach_ms = 0.0;
  double detect_ms_total = 0.0;
  // CPU time of the calling thread in the method's calls: robust to a busy machine, exact when
  // OpenCV runs single-threaded (--jobs > 1), an undercount when it hands work to other threads.
  double detect_cpu_ms_total = 0.0;
  double wall_s = 0.0;
  bool aborted = false;  // stopped early (unreadable frame)
  int planned_frames = 0;

  double ms_per_frame() const {
    return frames.empty() ? 0.0 : detect_ms_total / static_cast<double>(frames.size());
  }
  double cpu_ms_per_frame() const {
    return frames.empty() ? 0.0 : detect_cpu_ms_total / static_cast<double>(frames.size());
  }
};

// `on_frame` is called after each evaluated frame (for the progress bar); `cancel` stops the
// run early when set.
// With `revisit` (engine methods), the pass is followed by the revisit pass: every 10th frame
// again (teach+10, +20, ...), through Method::BeginRevisit, recorded in *revisit as method
// RevisitLabel(label, stride), stride 10: the model grown at the pass's stride, judged again.
SequenceRun RunSequence(const Sequence& sequence, const MethodSpec& method, int stride,
                        int max_frames, const std::function<void()>& on_frame = {},
                        const std::atomic<bool>* cancel = nullptr,
                        SequenceRun* revisit = nullptr);

// The same with a method that already holds the sequence's object (a site run's shared engine):
// no Teach, and the frames are detected through `method`.
SequenceRun RunSequenceWith(Method* method, const Sequence& sequence, const MethodSpec& spec,
                            int stride, int max_frames, const std::function<void()>& on_frame = {},
                            const std::atomic<bool>* cancel = nullptr);

// The label of a method's revisit pass after its pass at `stride`: "<label>@revisit" after the
// every-frame pass, "<label>@revisit-s<stride>" after the others.
std::string RevisitLabel(const std::string& method_label, int stride);

// OUT/<seq>.detections.csv: header `frame,object,confidence,x,y,w,h,polygon`, one row per
// reported detection.
Status WriteDetectionsCsv(const SequenceRun& run, const std::string& path);

// OUT/<seq>.frames.csv, one row per evaluated frame, for finding the frames a change affects:
// `frame,truth_x,truth_y,truth_w,truth_h,outcome,detections,best_iou,confidence,views,ms,
// inliers,matches,view,features,extract_ms,match_ms,source,track_ms,views_added`
// (truth empty where absent; confidence and source of the most confident detection, empty
// when none; views_added: views added on the frame, `g` marking a guided one, `!` one whose
// region misses the truth).
Status WriteFramesCsv(const SequenceRun& run, const Sequence& sequence, const std::string& path);

// Site runs: OUT/<seq>.cross.csv, one row per detection of ANOTHER object on the sequence's
// frames (false by construction): `frame,object,confidence,x,y,w,h,polygon,source,inliers,
// matches,view,truth_iou` (object: the other object's name; truth_iou: its box against the
// sequence's own object, empty where absent: near 1 means a look-alike took the object's place,
// near 0 a false match elsewhere in the frame).
Status WriteCrossCsv(const SequenceRun& run, const Sequence& sequence, const std::string& path);

}  // namespace reacq::eval
