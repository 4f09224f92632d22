// Stages 3 and 4 of Detect: global matching (every view of every object, through the shared
// index) and guided matching (each view of a tracked object, near where its track puts it), both
// verified by the frame's Verifier; and stage 5, the multiple-view reasoning that turns their
// hypotheses into at most one detection per object (paper Sec. 3.3).
//
// Which rule lives here: which views are verified (the index's shortlist with at least
// min_correspondences; every view of a followed object rematched first; for guided matching,
// every view of an object whose track's geometry held, with at least min_correspondences
// keypoints), the guided confirmation rules (guided_min_iou with the prediction, the refinement
// at guided_refine_radius_px kept when it has more inliers), one hypothesis
// per view (the guided one when it has more inliers), and BestPerModel (t_c_match).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <vector>

#include "core/engine/object_registry.h"
#include "core/engine/options.h"
#include "core/engine/verification.h"
#include "core/features/features.h"
#include "core/reasoning/reasoning.h"
#include "core/tracking/track.h"

namespace reacq {

// What global matching cost, by step (wall time, ms; DetectResult reports it).
struct GlobalMatchStats {
  IndexMatchStats index;   // the index's search and the exact rematch
  double verify_ms = 0.0;  // RANSAC and the Verifier's checks on every candidate view
  int candidates = 0;      // views handed to the Verifier
};

// Global matching: one pass over the shared index gives every view's correspondences; RANSAC
// runs only on views with enough of them, in parallel, each with the same seed. `followed` are
// the objects followed on this camera (IndexOptions::rematch_followed). One entry per candidate
// view, verified or not. `stats`, when given, receives the cost by step.
std::vector<std::optional<ViewHypothesis>> MatchGlobally(const ObjectRegistry& registry,
                                                         const FeatureSet& features,
                                                         const std::vector<int64_t>& followed,
                                                         const Verifier& verify,
                                                         const EngineOptions& options,
                                                         GlobalMatchStats* stats = nullptr);

// Guided matching: each view of a tracked object, near where its prediction puts it; a
// verification that does not confirm the prediction is dropped. Off with TrackOptions::guided.
// One entry per (object, view) tried.
std::vector<std::optional<ViewHypothesis>> MatchNearTracks(
    const ObjectRegistry& registry, const std::map<int64_t, TrackPrediction>& predictions,
    const FeatureSet& features, const std::vector<cv::Point2d>& frame_undistorted,
    const Verifier& verify, const EngineOptions& options);

// Multiple-view reasoning: one hypothesis per view (the global one unless the guided one has
// more inliers), in (object, view id) order, into `hypotheses`; returns the most confident of
// each object (BestPerModel) as detections, named. `global_of_guided`, when given, receives for
// each object whose detection is guided the same view's global verification, when there is one:
// the geometry a view cut on the guided route takes (issue 30: a guided estimate is sought near
// the track's prediction and carries its bias, which a view would keep for good).
std::vector<Detection> ReasonOverViews(const ObjectRegistry& registry,
                                       std::vector<std::optional<ViewHypothesis>> global,
                                       std::vector<std::optional<ViewHypothesis>> guided,
                                       const ReasoningOptions& options,
                                       std::vector<ViewHypothesis>* hypotheses,
                                       std::map<int64_t, Detection>* global_of_guided = nullptr);

}  // namespace reacq
