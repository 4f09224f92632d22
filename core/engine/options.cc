#include "core/engine/options.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <functional>
#include <sstream>

#include "core/common/numbers.h"

namespace reacq {

Status EngineOptions::Check() const {
  REACQ_RETURN_IF_ERROR(features.Check());
  REACQ_RETURN_IF_ERROR(matching.Check());
  REACQ_RETURN_IF_ERROR(ransac.Check());
  REACQ_RETURN_IF_ERROR(confidence.Check());
  REACQ_RETURN_IF_ERROR(reasoning.Check());
  REACQ_RETURN_IF_ERROR(augmentation.Check());
  if (min_model_keypoints < 4) {
    return InvalidArgument("min_model_keypoints = " + std::to_string(min_model_keypoints) +
                           " must be >= 4 (a homography needs 4 points)");
  }
  if (min_correspondences < 4) {
    return InvalidArgument("min_correspondences = " + std::to_string(min_correspondences) +
                           " must be >= 4");
  }
  if (min_inliers < 0) {
    return InvalidArgument("min_inliers = " + std::to_string(min_inliers) +
                           " must be >= 0 (0 = no bar beyond t_c)");
  }
  if (min_distinct_inliers < 0) {
    return InvalidArgument("min_distinct_inliers = " + std::to_string(min_distinct_inliers) +
                           " must be >= 0 (0 = no bar)");
  }
  REACQ_RETURN_IF_ERROR(index.Check());
  REACQ_RETURN_IF_ERROR(track.Check());
  if (matcher != "exhaustive" && matcher != "index") {
    return InvalidArgument("matcher = '" + matcher + "' must be 'exhaustive' or 'index'");
  }
  return Status::Ok();
}

// The structs' initialisers are the product's defaults (what measured best on real frames:
// docs/TUNING.md); the paper's Table 2 is this one override of them.
EngineOptions EngineOptions::Paper() {
  EngineOptions o;
  o.features.contrast_threshold = 0.04;
  o.matching.min_similarity = 0.9;
  o.matching.max_distance_ratio = 1.0;  // no distinctiveness test
  o.ransac.num_iterations = 600;
  o.ransac.inlier_threshold_px = 10.0;
  o.ransac.seed = 0;
  o.confidence.alpha = 1.0 / 12.0;
  o.confidence.t_c = 0.10;
  o.confidence.max_view_size = 0;  // |v| uncapped
  o.reasoning.t_c_match = 0.10;
  o.reasoning.sanity.max_depth_ratio = 0.0;
  o.reasoning.sanity.max_anisotropy = 0.0;
  o.reasoning.weak_confidence = 0.0;  // no weak-evidence tests
  o.reasoning.weak_min_inlier_ratio = 0.0;
  o.reasoning.weak_max_anisotropy = 0.0;
  o.min_inliers = 0;
  o.min_distinct_inliers = 0;
  o.augmentation.h_min = 1.2;
  o.augmentation.d_min_m = 0.5;
  o.augmentation.new_view_static_keyframes = 0;
  o.track.enabled = false;  // the paper has no tracking
  return o;
}

EngineOptions EngineOptions::Defaults() { return EngineOptions(); }

StatusOr<EngineOptions> PresetOptions(const std::string& name) {
  if (name == "paper") return EngineOptions::Paper();
  if (name == "default" || name == "defaults") return EngineOptions::Defaults();
  return InvalidArgument("unknown preset '" + name + "' (known: default, paper)");
}

namespace {

std::string Normalise(std::string name) {
  std::replace(name.begin(), name.end(), '-', '_');
  return name;
}

std::string Fmt(double v) {
  std::ostringstream s;
  s.precision(10);
  s << v;
  return s.str();
}

bool ParseNumber(const std::string& text, double* out) {
  // Accept fractions like "1/12" (alpha is given that way in the spec).
  const size_t slash = text.find('/');
  if (slash != std::string::npos) {
    double a, b;
    if (!ParseDouble(text.substr(0, slash), &a) || !ParseDouble(text.substr(slash + 1), &b) ||
        b == 0.0) {
      return false;
    }
    *out = a / b;
    return true;
  }
  return ParseDouble(text, out);
}

bool ParseInt(const std::string& text, long long* out) {
  int64_t v = 0;
  if (!ParseInt64(text, &v)) return false;
  *out = v;
  return true;
}

bool ParseBool(std::string text, bool* out) {
  std::transform(text.begin(), text.end(), text.begin(), ::tolower);
  if (text == "1" || text == "true" || text == "on" || text == "yes") {
    *out = true;
    return true;
  }
  if (text == "0" || text == "false" || text == "off" || text == "no") {
    *out = false;
    return true;
  }
  return false;
}

struct Entry {
  const char* name;
  const char* description;
  std::function<std::string(const EngineOptions&)> get;
  std::function<bool(EngineOptions*, const std::string&)> set;
};

template <typename T>
Entry DoubleEntry(const char* name, const char* description, T EngineOptions::*group,
                  double T::*field) {
  return {name, description,
          [=](const EngineOptions& o) { return Fmt(o.*group.*field); },
          [=](EngineOptions* o, const std::string& v) {
            double d;
            if (!ParseNumber(v, &d)) return false;
            (o->*group).*field = d;
            return true;
          }};
}

template <typename T, typename I>
Entry IntEntry(const char* name, const char* description, T EngineOptions::*group, I T::*field) {
  return {name, description,
          [=](const EngineOptions& o) { return std::to_string(o.*group.*field); },
          [=](EngineOptions* o, const std::string& v) {
            long long i;
            if (!ParseInt(v, &i)) return false;
            if (std::is_unsigned<I>::value && i < 0) return false;
            (o->*group).*field = static_cast<I>(i);
            return true;
          }};
}

template <typename T>
Entry BoolEntry(const char* name, const char* description, T EngineOptions::*group,
                bool T::*field) {
  return {name, description,
          [=](const EngineOptions& o) { return std::string(o.*group.*field ? "true" : "false"); },
          [=](EngineOptions* o, const std::string& v) { return ParseBool(v, &((o->*group).*field)); }};
}

Entry TopIntEntry(const char* name, const char* description, int EngineOptions::*field) {
  return {name, description, [=](const EngineOptions& o) { return std::to_string(o.*field); },
          [=](EngineOptions* o, const std::string& v) {
            long long i;
            if (!ParseInt(v, &i)) return false;
            o->*field = static_cast<int>(i);
            return true;
          }};
}

const std::vector<Entry>& Table() {
  static const std::vector<Entry> table = {
      IntEntry("N", "RANSAC iterations", &EngineOptions::ransac, &RansacOptions::num_iterations),
      DoubleEntry("s_min", "minimum descriptor dot product for a match", &EngineOptions::matching,
                  &MatchOptions::min_similarity),
      DoubleEntry("ratio", "distinctiveness: best/second-best descriptor distance ratio (1 = off)",
                  &EngineOptions::matching, &MatchOptions::max_distance_ratio),
      DoubleEntry("t_d", "RANSAC inlier distance, px", &EngineOptions::ransac,
                  &RansacOptions::inlier_threshold_px),
      IntEntry("refit_rounds", "least-squares refits on the inliers", &EngineOptions::ransac,
               &RansacOptions::refit_rounds),
      DoubleEntry("refit_threshold_px", "RANSAC refit: fit only inliers this close, px",
                  &EngineOptions::ransac, &RansacOptions::refit_threshold_px),
      IntEntry("seed", "RANSAC random seed", &EngineOptions::ransac, &RansacOptions::seed),
      DoubleEntry("alpha", "inlier-count discount of the confidence (full weight at 1/alpha)",
                  &EngineOptions::confidence, &ConfidenceOptions::alpha),
      IntEntry("max_view_size", "cap on |v| in the confidence, keypoints (0 = no cap)",
               &EngineOptions::confidence, &ConfidenceOptions::max_view_size),
      DoubleEntry("t_c", "minimum single-view confidence", &EngineOptions::confidence,
                  &ConfidenceOptions::t_c),
      DoubleEntry("t_c_match", "minimum model confidence to report", &EngineOptions::reasoning,
                  &ReasoningOptions::t_c_match),
      DoubleEntry("overlap_iou", "IoU at which two models' detections compete",
                  &EngineOptions::reasoning, &ReasoningOptions::overlap_iou),
      DoubleEntry("high_confidence", "both detections above this survive an overlap",
                  &EngineOptions::reasoning, &ReasoningOptions::high_confidence),
      DoubleEntry("weak_confidence",
                  "below this confidence a hypothesis needs the weak_* tests too (0 = none)",
                  &EngineOptions::reasoning, &ReasoningOptions::weak_confidence),
      DoubleEntry("weak_min_inlier_ratio",
                  "weak hypothesis: share of its correspondences that must be inliers",
                  &EngineOptions::reasoning, &ReasoningOptions::weak_min_inlier_ratio),
      DoubleEntry("weak_max_anisotropy",
                  "weak hypothesis: largest stretch ratio at the gesture's centroid (0 = any)",
                  &EngineOptions::reasoning, &ReasoningOptions::weak_max_anisotropy),
      DoubleEntry("incumbent_margin",
                  "an overlap is won by the object reported there on the camera's last frame "
                  "unless the other is this many times more confident",
                  &EngineOptions::reasoning, &ReasoningOptions::incumbent_margin),
      {"min_area_ratio", "minimum projected/view area ratio of a sane homography",
       [](const EngineOptions& o) { return Fmt(o.reasoning.sanity.min_area_ratio); },
       [](EngineOptions* o, const std::string& v) {
         return ParseNumber(v, &o->reasoning.sanity.min_area_ratio);
       }},
      {"max_area_ratio", "maximum projected/view area ratio of a sane homography",
       [](const EngineOptions& o) { return Fmt(o.reasoning.sanity.max_area_ratio); },
       [](EngineOptions* o, const std::string& v) {
         return ParseNumber(v, &o->reasoning.sanity.max_area_ratio);
       }},
      {"min_inside_fraction", "minimum fraction of the projected gesture inside the frame",
       [](const EngineOptions& o) { return Fmt(o.reasoning.sanity.min_inside_fraction); },
       [](EngineOptions* o, const std::string& v) {
         return ParseNumber(v, &o->reasoning.sanity.min_inside_fraction);
       }},
      {"max_depth_ratio",
       "maximum far/near depth ratio across the gesture of a sane homography (0 = no limit)",
       [](const EngineOptions& o) { return Fmt(o.reasoning.sanity.max_depth_ratio); },
       [](EngineOptions* o, const std::string& v) {
         return ParseNumber(v, &o->reasoning.sanity.max_depth_ratio);
       }},
      {"max_anisotropy",
       "maximum stretch ratio (largest / smallest singular value of the homography's Jacobian) "
       "across the gesture of a sane homography (0 = no limit)",
       [](const EngineOptions& o) { return Fmt(o.reasoning.sanity.max_anisotropy); },
       [](EngineOptions* o, const std::string& v) {
         return ParseNumber(v, &o->reasoning.sanity.max_anisotropy);
       }},
      {"augmentation", "grow models with new views (false = single view, the paper's ablation)",
       [](const EngineOptions& o) {
         return std::string(o.augmentation.enabled ? "true" : "false");
       },
       [](EngineOptions* o, const std::string& v) {
         return ParseBool(v, &o->augmentation.enabled);
       }},
      DoubleEntry("h_min", "minimum scale change for a new view", &EngineOptions::augmentation,
                  &AugmentationOptions::h_min),
      DoubleEntry("d_min", "minimum robot displacement for a new view, m",
                  &EngineOptions::augmentation, &AugmentationOptions::d_min_m),
      IntEntry("min_frame_gap", "frames between new views when the pose is unknown",
               &EngineOptions::augmentation, &AugmentationOptions::min_frame_gap),
      IntEntry("min_inliers_for_new_view", "drift guard: inliers of the source hypothesis",
               &EngineOptions::augmentation, &AugmentationOptions::min_inliers_for_new_view),
      DoubleEntry("t_c_augment", "drift guard: confidence of the source hypothesis",
                  &EngineOptions::augmentation, &AugmentationOptions::t_c_augment),
      IntEntry("max_views", "views per model (when full the most scale-redundant is replaced)",
               &EngineOptions::augmentation, &AugmentationOptions::max_views),
      IntEntry("new_view_static_keyframes",
               "drift guard: earlier frames kept per camera with tracks; a new view drops the "
               "keypoints one shows at the same place while the object was elsewhere (0 = off)",
               &EngineOptions::augmentation, &AugmentationOptions::new_view_static_keyframes),
      DoubleEntry("new_view_static_spacing_s", "seconds between those earlier frames",
                  &EngineOptions::augmentation, &AugmentationOptions::new_view_static_spacing_s),
      DoubleEntry("new_view_static_radius_px",
                  "px within which an earlier frame's keypoint is at the same place",
                  &EngineOptions::augmentation, &AugmentationOptions::new_view_static_radius_px),
      IntEntry("max_features", "SIFT keypoints kept per frame, the strongest (0 = all)",
               &EngineOptions::features, &FeatureOptions::max_features),
      IntEntry("max_view_keypoints", "keypoints kept per view, the strongest (0 = all)",
               &EngineOptions::features, &FeatureOptions::max_view_keypoints),
      IntEntry("max_working_side_px",
               "frames with a longer side above this are downscaled to it for extraction; "
               "results stay in the frame's pixels (0 = off)",
               &EngineOptions::features, &FeatureOptions::max_working_side_px),
      IntEntry("octave_layers", "SIFT scales per octave", &EngineOptions::features,
               &FeatureOptions::octave_layers),
      DoubleEntry("contrast_threshold", "SIFT contrast threshold", &EngineOptions::features,
                  &FeatureOptions::contrast_threshold),
      DoubleEntry("edge_threshold", "SIFT edge threshold", &EngineOptions::features,
                  &FeatureOptions::edge_threshold),
      DoubleEntry("sigma", "SIFT base blur", &EngineOptions::features, &FeatureOptions::sigma),
      TopIntEntry("min_model_keypoints", "keypoints a gesture needs to become a model",
                  &EngineOptions::min_model_keypoints),
      TopIntEntry("min_correspondences", "correspondences a view needs before RANSAC",
                  &EngineOptions::min_correspondences),
      TopIntEntry("min_inliers", "RANSAC inliers a hypothesis needs to be verified (0 = t_c only)",
                  &EngineOptions::min_inliers),
      TopIntEntry("min_distinct_inliers",
                  "of them at distinct view and frame locations, within 1 px (0 = no bar)",
                  &EngineOptions::min_distinct_inliers),
      IntEntry("index_leaves_checked", "index: tree leaves visited per frame feature",
               &EngineOptions::index, &IndexOptions::leaves_checked),
      IntEntry("index_min_descriptors",
               "index: below this many view descriptors search exhaustively", &EngineOptions::index,
               &IndexOptions::min_descriptors),
      BoolEntry("index_rematch",
                "index: shortlisted views are matched again by the exact rule (every frame "
                "feature)",
                &EngineOptions::index, &IndexOptions::rematch),
      BoolEntry("index_rematch_followed",
                "index: every view of an object followed on the frame's camera (a track, or a "
                "verified detection within track_max_gap_s) is matched by the exact rule first, "
                "within the budget",
                &EngineOptions::index, &IndexOptions::rematch_followed),
      IntEntry("index_shortlist_min_matches",
               "index: index correspondences that shortlist a view for the exact rule",
               &EngineOptions::index, &IndexOptions::shortlist_min_matches),
      IntEntry("index_rematch_budget_pairs",
               "index: exact work per frame on shortlisted views, view x frame features",
               &EngineOptions::index, &IndexOptions::rematch_budget_pairs),
      BoolEntry("index_past_budget_by_object",
                "index: past the budget, an object's other views are verified only when a view "
                "of it was verified among the exact views and each object's best-ranked one",
                &EngineOptions::index, &IndexOptions::past_budget_by_object),
      IntEntry("index_branching", "index: children per tree node", &EngineOptions::index,
               &IndexOptions::branching),
      IntEntry("index_depth", "index: tree depth", &EngineOptions::index, &IndexOptions::depth),
      BoolEntry("track", "follow objects between reacquisitions on consecutive frames of a camera",
                &EngineOptions::track, &TrackOptions::enabled),
      IntEntry("track_max_frames", "track: frames reported without a verified detection",
               &EngineOptions::track, &TrackOptions::max_frames),
      DoubleEntry("track_max_gap_s", "track: seconds reported without a verified detection",
                  &EngineOptions::track, &TrackOptions::max_gap_s),
      DoubleEntry("track_max_step_s",
                  "track: a camera frame more than this after the track's last frame ends it, s",
                  &EngineOptions::track, &TrackOptions::max_step_s),
      {"track_method",
       "track: how a track predicts: lk (Lucas-Kanade), csrt or kcf (OpenCV's box trackers), or "
       "auto (per track at each seed: lk on a region with at least twice track_min_points "
       "corners, else csrt)",
       [](const EngineOptions& o) { return o.track.method; },
       [](EngineOptions* o, const std::string& v) {
         o->track.method = v;
         return true;
       }},
      IntEntry("track_window_px", "track: Lucas-Kanade window, px", &EngineOptions::track,
               &TrackOptions::window_px),
      IntEntry("track_pyramid_levels", "track: Lucas-Kanade pyramid levels", &EngineOptions::track,
               &TrackOptions::pyramid_levels),
      IntEntry("track_max_points", "track: corner points seeded in the region",
               &EngineOptions::track, &TrackOptions::max_points),
      DoubleEntry("track_seed_inset",
                  "track: corners are sought in the region shrunk to this linear fraction",
                  &EngineOptions::track, &TrackOptions::seed_inset),
      IntEntry("track_min_points", "track: points that must survive for a prediction",
               &EngineOptions::track, &TrackOptions::min_points),
      IntEntry("track_max_cameras",
               "track: cameras whose tracks are kept; past it the least recently seen drops its "
               "tracks",
               &EngineOptions::track, &TrackOptions::max_cameras),
      IntEntry("track_max_per_camera",
               "track: tracks kept per camera; past it a new one replaces the least confident if "
               "more confident (a teach always gets one)",
               &EngineOptions::track, &TrackOptions::max_per_camera),
      DoubleEntry("track_max_fb_error_px", "track: forward-backward error of a kept point, px",
                  &EngineOptions::track, &TrackOptions::max_fb_error_px),
      DoubleEntry("track_min_inlier_fraction",
                  "track: share of the points the per-frame motion must explain",
                  &EngineOptions::track, &TrackOptions::min_inlier_fraction),
      {"track_motion", "track: per-frame motion model: similarity, affine or homography",
       [](const EngineOptions& o) { return o.track.motion; },
       [](EngineOptions* o, const std::string& v) {
         o->track.motion = v;
         return true;
       }},
      DoubleEntry("track_max_step_scale", "track: symmetric scale change allowed per frame",
                  &EngineOptions::track, &TrackOptions::max_step_scale),
      DoubleEntry("track_min_ncc",
                  "track: appearance correlation against the last verified detection",
                  &EngineOptions::track, &TrackOptions::min_ncc),
      IntEntry("track_normalise_window_px",
               "track: Lucas-Kanade falls back to local-contrast-normalised frames, window px (0 = no)",
               &EngineOptions::track, &TrackOptions::normalise_window_px),
      DoubleEntry("track_bridge_max_s",
                  "track: a region whose appearance changed is still reported this long, s (0 = no)",
                  &EngineOptions::track, &TrackOptions::bridge_max_s),
      DoubleEntry("track_bridge_min_ncc_previous",
                  "track: bridge: appearance correlation against the track's previous frame",
                  &EngineOptions::track, &TrackOptions::bridge_min_ncc_previous),
      DoubleEntry("track_bridge_min_ncc_normalised",
                  "track: bridge: or this correlation of the contrast-normalised patches",
                  &EngineOptions::track, &TrackOptions::bridge_min_ncc_normalised),
      IntEntry("track_bridge_motion_frames",
               "track: bridge: frames over which the ring's motion is compared with the region's",
               &EngineOptions::track, &TrackOptions::bridge_motion_frames),
      DoubleEntry("track_bridge_max_ring_explained",
                  "track: bridge: most share of the ring corners that may move with the region",
                  &EngineOptions::track, &TrackOptions::bridge_max_ring_explained),
      IntEntry("track_bridge_min_ring_points",
               "track: bridge: ring corners, tracked long enough, it needs",
               &EngineOptions::track, &TrackOptions::bridge_min_ring_points),
      IntEntry("track_ring_max_points", "track: corners tracked around a region for the bridge",
               &EngineOptions::track, &TrackOptions::ring_max_points),
      DoubleEntry("track_confidence_half_life_s",
                  "track: a tracked result's confidence halves every this many seconds",
                  &EngineOptions::track, &TrackOptions::confidence_half_life_s),
      BoolEntry("guided", "guided reacquisition near a track's prediction", &EngineOptions::track,
                &TrackOptions::guided),
      DoubleEntry("guided_radius_px", "guided: search radius around a predicted feature, px",
                  &EngineOptions::track, &TrackOptions::guided_radius_px),
      DoubleEntry("guided_min_similarity", "guided: minimum descriptor dot product",
                  &EngineOptions::track, &TrackOptions::guided_min_similarity),
      DoubleEntry("guided_ratio",
                  "guided: best/second-best distance ratio within the radius (1 = off)",
                  &EngineOptions::track, &TrackOptions::guided_max_distance_ratio),
      DoubleEntry("guided_refine_radius_px",
                  "guided: radius of the refinement around the verified homography, px (0 = off)",
                  &EngineOptions::track, &TrackOptions::guided_refine_radius_px),
      DoubleEntry("guided_refine_similarity", "guided: similarity bar of the refinement",
                  &EngineOptions::track, &TrackOptions::guided_refine_similarity),
      DoubleEntry("guided_min_iou",
                  "guided: overlap of a guided hypothesis with the predicted region (IoU)",
                  &EngineOptions::track, &TrackOptions::guided_min_iou),
      DoubleEntry("guided_simpler_model",
                  "guided: report a similarity/affine explaining this share of the inliers",
                  &EngineOptions::track, &TrackOptions::guided_simpler_model),
      DoubleEntry("guided_h_min", "guided: minimum scale change for a new view",
                  &EngineOptions::track, &TrackOptions::guided_h_min),
      DoubleEntry("guided_augment_min_iou",
                  "guided: a new view's region must overlap the track's prediction this much",
                  &EngineOptions::track, &TrackOptions::guided_augment_min_iou),
      DoubleEntry("guided_augment_min_track_scale",
                  "guided: a new view needs the track's own scale change since the object's last "
                  "view to be at least this (0 = no test)",
                  &EngineOptions::track, &TrackOptions::guided_augment_min_track_scale),
      IntEntry("guided_min_frame_gap",
               "guided: frames between views from guided verifications when the pose is unknown",
               &EngineOptions::track, &TrackOptions::guided_min_frame_gap),
      IntEntry("guided_min_inliers_for_new_view", "guided: drift guard, inliers of the source",
               &EngineOptions::track, &TrackOptions::guided_min_inliers_for_new_view),
      DoubleEntry("guided_t_c_augment", "guided: drift guard, confidence of the source",
                  &EngineOptions::track, &TrackOptions::guided_t_c_augment),
      DoubleEntry("track_min_seed_confidence",
                  "track: a verified detection below this confidence starts no track",
                  &EngineOptions::track, &TrackOptions::min_seed_confidence),
      IntEntry("track_min_seed_inliers",
               "track: a verified detection with fewer inliers starts no track",
               &EngineOptions::track, &TrackOptions::min_seed_inliers),
      BoolEntry("guided_augment_needs_identity",
                "guided: a view is added only on a track once verified globally at the drift "
                "guards",
                &EngineOptions::track, &TrackOptions::guided_augment_needs_identity),
      IntEntry("reacquire_every_n",
               "full reacquisition every n-th frame while a camera's objects are tracked (1 = all)",
               &EngineOptions::track, &TrackOptions::reacquire_every_n),
      BoolEntry("trackable_only",
                "a gesture with too few keypoints for a model is taught as trackable only",
                &EngineOptions::track, &TrackOptions::allow_trackable_only),
      {"matcher", "'index' (shared approximate index) or 'exhaustive'",
       [](const EngineOptions& o) { return o.matcher; },
       [](EngineOptions* o, const std::string& v) {
         o->matcher = v;
         return true;
       }},
  };
  return table;
}

// The deployer's settings: what a site changes for its robots, cameras and memory, not for
// accuracy (at most 20; docs/TUNING.md has the rest).
constexpr const char* kSettings[] = {
    "augmentation",          // grow models, or keep the taught view only
    "max_views",             // views per object (memory, docs/MEMORY.md)
    "d_min",                 // the robot's displacement between views, m (the site's scale)
    "t_c_match",             // the confidence a reported detection needs
    "min_model_keypoints",   // how textured a gesture must be to teach
    "trackable_only",        // teach a gesture too poor for a model as trackable only
    "max_features",          // SIFT keypoints per frame (CPU)
    "max_view_keypoints",    // keypoints per view (memory per view)
    "max_working_side_px",   // frames downscaled for extraction (CPU and memory)
    "track",                 // follow objects between reacquisitions
    "track_max_gap_s",       // how long a track reports without a verification
    "track_confidence_half_life_s",  // how fast a tracked result's confidence decays
    "track_max_cameras",     // cameras that keep tracks (memory)
    "track_max_per_camera",  // tracks per camera (memory)
    "reacquire_every_n",     // full reacquisition every n-th tracked frame (CPU)
};

// Alternatives under measurement, not on the product's path.
constexpr const char* kExperiments[] = {
    "matcher",       // the exhaustive rule: the reference the index is measured against
    "track_method",  // csrt: the other backend (issue 30 chooses by measurement)
    "track_motion",  // affine / homography per-frame motion (similarity measured best)
};

OptionTier TierOf(const std::string& name) {
  for (const char* s : kSettings) {
    if (name == s) return OptionTier::kSetting;
  }
  for (const char* s : kExperiments) {
    if (name == s) return OptionTier::kExperiment;
  }
  return OptionTier::kTuning;
}

}  // namespace

std::vector<std::string> TieredOptionNames() {
  std::vector<std::string> out(std::begin(kSettings), std::end(kSettings));
  out.insert(out.end(), std::begin(kExperiments), std::end(kExperiments));
  return out;
}

const char* TierName(OptionTier tier) {
  switch (tier) {
    case OptionTier::kSetting: return "setting";
    case OptionTier::kTuning: return "tuning";
    case OptionTier::kExperiment: return "experiment";
  }
  return "tuning";
}

std::vector<OptionInfo> DescribeOptions() {
  const EngineOptions defaults = EngineOptions::Defaults();
  std::vector<OptionInfo> out;
  for (const Entry& e : Table()) {
    out.push_back({e.name, e.description, e.get(defaults), TierOf(e.name)});
  }
  return out;
}

bool IsRemovedOption(const std::string& name) {
  // Removed in issue 29 (session 17): no preset used them, and docs/TUNING-LOG.md records each as
  // tried and not adopted.
  static const char* const kRemoved[] = {
      "upsample_below_px",          "normalize_contrast",       "simpler_model",
      "ransac_stop_confidence",     "new_view_inlier_hull_scale", "guided_min_inliers",
      "track_min_guided_support",   "guided_augment_max_anisotropy"};
  const std::string n = Normalise(name);
  return std::any_of(std::begin(kRemoved), std::end(kRemoved),
                     [&](const char* r) { return n == r; });
}

Status SetOption(EngineOptions* options, const std::string& name, const std::string& value) {
  const std::string n = Normalise(name);
  if (IsRemovedOption(n)) {
    return InvalidArgument("engine option '" + name +
                           "' was removed: tried and not adopted (docs/TUNING.md, \"Removed\")");
  }
  for (const Entry& e : Table()) {
    if (n == e.name) {
      if (!e.set(options, value)) {
        return InvalidArgument("option " + n + ": cannot parse value '" + value + "'");
      }
      return Status::Ok();
    }
  }
  return InvalidArgument("unknown engine option '" + name + "'");
}

StatusOr<std::string> GetOption(const EngineOptions& options, const std::string& name) {
  const std::string n = Normalise(name);
  for (const Entry& e : Table()) {
    if (n == e.name) return e.get(options);
  }
  return InvalidArgument("unknown engine option '" + name + "'");
}

}  // namespace reacq
