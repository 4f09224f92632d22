// The methods reacq-eval compares, behind one interface: the engine (`reacq`: multi-view with
// augmentation; `single-view`: augmentation off, the paper's ablation), a find-object-like
// single-view SIFT + RANSAC matcher (`sv-sift`), OpenCV's trackers a user would otherwise pick
// (`csrt`, `kcf`, `tld`, `medianflow`, initialised on the teach box) and `oracle` (reports the
// ground truth: a check of the tool itself, which must score 1.0 everywhere).
//
// The engine methods go through the public Reacquirer API exactly as the server does.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/common/status.h"
#include "core/engine/options.h"
#include "tests/eval/metrics.h"

namespace reacq {
class Reacquirer;
}  // namespace reacq

namespace reacq::eval {

// One method as run: its kind, the label that names it in outputs (the kind, or the kind with
// per-method overrides, e.g. "reacq+s_min=0.85"), and for engine methods the options.
struct MethodSpec {
  std::string kind;   // one of KnownMethods()
  std::string label;  // unique in a run; safe as a folder name
  EngineOptions engine;
  std::vector<std::pair<std::string, std::string>> overrides;  // of this method, for the record
  bool is_engine() const { return kind == "reacq" || kind == "single-view"; }
};

// All method kinds, in the order of the tool's help.
const std::vector<std::string>& KnownMethods();
// Empty when `kind` can run in this build, else why not (e.g. built without opencv_tracking).
std::string MethodUnavailableReason(const std::string& kind);

struct MethodDetection {
  double confidence = 1.0;
  std::vector<Point> polygon;  // the reported region, frame px
  // What the matcher saw, where the method says (engine, sv-sift); -1 otherwise.
  int num_inliers = -1;
  int num_matches = -1;
  int view_index = -1;  // the engine's matched view (0 = the teach view)
  // The engine's source: "reacquired" (verified) or "tracked"; empty for other methods.
  std::string source;
  double anisotropy = -1.0;  // the engine's ViewHypothesis::anisotropy; -1 where unknown
  bool guided = false;  // reacquired from correspondences sought near the track's prediction
  bool bridged = false;  // tracked, by the appearance bridge (Detection::bridged)
  std::string object;  // site runs' cross-detections: the other object's name
};

// A view the engine added on a frame, with the region it was cut from.
struct AddedView {
  std::vector<Point> polygon;
  bool guided = false;  // from a guided (track-predicted) verification
};

struct MethodStep {
  std::vector<MethodDetection> detections;
  int num_views = -1;  // views in the model after this frame; -1 for methods without a model
  // The engine's own figures for the frame (DetectResult); -1 for other methods.
  int num_frame_features = -1;
  double extract_ms = -1;
  double match_ms = -1;
  double track_ms = -1;
  std::vector<AddedView> views_added;
  int cross_detections = 0;   // detections of other objects (site runs); 0 for other methods
  std::vector<MethodDetection> cross;  // those detections, with MethodDetection::object set
  int overlaps_resolved = 0;  // DetectResult::overlaps_resolved (engine methods)
  std::string track_end;  // the taught object's track ended on this frame: why (TrackEnd::check)
  std::string track_state;  // its track's state after the frame (TrackStateName), "" = none
};

struct TeachInput {
  const cv::Mat* image = nullptr;  // BGR
  std::vector<Point> polygon;
  std::string name;
  int64_t timestamp_ns = 0;
};

struct FrameInput {
  const cv::Mat* image = nullptr;  // BGR
  int frame = 0;                   // 1-based
  int64_t timestamp_ns = 0;
  std::optional<Box> truth;  // used by `oracle` only
};

class Method {
 public:
  virtual ~Method() = default;
  // A failure (e.g. too few keypoints in the gesture) is reported, and the run goes on with no
  // detections: that is the method's honest outcome on the sequence.
  virtual Status Teach(const TeachInput& input) = 0;
  virtual StatusOr<MethodStep> Detect(const FrameInput& input) = 0;
  // Views of the model right after Teach (-1 for methods without a model).
  virtual int num_views() const { return -1; }
  // The revisit pass (--revisit): the model as grown so far, detected again as from another
  // camera after a cut (no tracks) and with augmentation off. Engine methods only.
  virtual bool CanRevisit() const { return false; }
  virtual Status BeginRevisit() { return FailedPrecondition("this method has no model to revisit"); }
};

StatusOr<std::unique_ptr<Method>> CreateMethod(const MethodSpec& spec);

// A method over a shared engine that already holds object `object_id` (site runs): Detect sends
// the frames as camera `camera` and reports that object's detections; every other object's
// detection on the frame is counted in MethodStep::cross_detections. Teach is refused.
std::unique_ptr<Method> CreateSharedEngineMethod(Reacquirer* engine, int64_t object_id,
                                                 const std::string& camera);

}  // namespace reacq::eval
