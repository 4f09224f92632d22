#include "core/engine/growth_policy.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/augmentation/augmentation.h"
#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"

namespace reacq {

namespace {

// The guided guards: a guided verification confirms where the track is, not what it is, so it
// grows the model only on a track that agrees with it and was once verified globally; it then
// meets the guided guards in place of the global ones. nullopt when it may not grow the model.
std::optional<AugmentationOptions> GuidedGuards(const Object& o, const Detection& d,
                                                const GrowthContext& ctx,
                                                const EngineOptions& options) {
  const TrackOptions& topt = options.track;
  AugmentationOptions guards = options.augmentation;
  auto pred = ctx.predictions->find(o.id);
  const double agree =
      pred == ctx.predictions->end() ? 0.0 : HullIoU(d.polygon, pred->second.polygon);
  if (agree < topt.guided_augment_min_iou) {
    spdlog::debug("augment: object {} not augmented: guided region overlaps the track's by {}",
                  o.id, agree);
    return std::nullopt;
  }
  if (topt.guided_augment_min_track_scale > 0.0) {
    double moved = 1.0;
    if (ctx.tracks) {
      if (auto m = ctx.tracks->motion_scale.find(o.id); m != ctx.tracks->motion_scale.end()) {
        moved = m->second;
      }
    }
    const double change = std::max(moved, 1.0 / moved);
    if (!(change >= topt.guided_augment_min_track_scale)) {
      spdlog::debug(
          "augment: object {} not augmented: guided, and its track's own scale changed by "
          "{:.3f} since its last view (< {})",
          o.id, change, topt.guided_augment_min_track_scale);
      return std::nullopt;
    }
  }
  if (topt.guided_augment_needs_identity) {
    const CameraTracks::PendingSeed* seed = nullptr;
    if (ctx.tracks) {
      if (auto s = ctx.tracks->pending.find(o.id); s != ctx.tracks->pending.end()) {
        seed = &s->second;
      }
    }
    if (seed == nullptr || !PassesDriftGuards(seed->identity.confidence, seed->identity.inliers,
                                              options.augmentation)) {
      spdlog::debug(
          "augment: object {} not augmented: guided, and its track was never verified "
          "globally at the drift guards (best {:.3f}, {} inliers)",
          o.id, seed ? seed->identity.confidence : 0.0, seed ? seed->identity.inliers : 0);
      return std::nullopt;
    }
  }
  guards.h_min = topt.guided_h_min;
  guards.min_frame_gap = std::max(guards.min_frame_gap, topt.guided_min_frame_gap);
  guards.min_inliers_for_new_view = topt.guided_min_inliers_for_new_view;
  guards.t_c_augment = topt.guided_t_c_augment;
  return guards;
}

// The static-scene guard: of the region's keypoints `inside`, those an earlier frame showed at
// the same place while the object was verified elsewhere are the scene's, and are dropped.
std::vector<int> WithoutStaticScene(const Object& o, const Detection& d, std::vector<int> inside,
                                    const GrowthContext& ctx, const EngineOptions& options) {
  const FeatureSet& features = *ctx.features;
  const cv::Rect2d box = BoundingBox(d.polygon);
  std::vector<bool> scene(inside.size(), false);
  int frames_used = 0;
  for (const CameraTracks::Keyframe& k : ctx.tracks->keyframes) {
    if (k.features.image_width != features.image_width ||
        k.features.image_height != features.image_height || k.ns >= ctx.frame->timestamp_ns) {
      continue;
    }
    auto there = k.verified.find(o.id);
    if (there == k.verified.end() || (BoundingBox(there->second) & box).area() > 0.0) {
      continue;
    }
    ++frames_used;
    const std::vector<bool> there_then = SeenAtTheSamePlace(
        features, inside, k.features, options.augmentation.new_view_static_radius_px);
    for (size_t i = 0; i < scene.size(); ++i) scene[i] = scene[i] || there_then[i];
  }
  std::vector<int> kept;
  for (size_t i = 0; i < inside.size(); ++i) {
    if (!scene[i]) kept.push_back(inside[i]);
  }
  spdlog::debug(
      "augment: object {}: {} of the region's {} keypoints were the scene's in {} earlier "
      "frame(s) with the object elsewhere",
      o.id, inside.size() - kept.size(), inside.size(), frames_used);
  return kept;
}

}  // namespace

View CutView(const Frame& frame, const FeatureSet& selected, const CameraCalibration& camera) {
  View view;
  view.timestamp_ns = frame.timestamp_ns;
  view.camera_id = frame.camera_id;
  view.robot_pose = frame.robot_pose;
  view.image_width = selected.image_width;
  view.image_height = selected.image_height;
  view.points = selected.points;
  view.points_undistorted = UndistortPoints(camera, selected.points);
  view.descriptors = selected.descriptors;
  return view;
}

std::optional<ProposedView> ProposeView(const Object& o, const Detection& d,
                                        int64_t frames_since_last_view, const GrowthContext& ctx,
                                        const EngineOptions& options) {
  const FeatureSet& features = *ctx.features;
  std::vector<ViewHypothesis> matching;
  const ViewHypothesis* best = nullptr;
  for (const ViewHypothesis& h : *ctx.hypotheses) {
    if (h.object_id == o.id) matching.push_back(h);
  }
  for (const ViewHypothesis& h : matching) {
    if (h.view_id == d.view_id) best = &h;
  }
  if (best == nullptr) return std::nullopt;
  AugmentationOptions guards = options.augmentation;
  if (best->guided) {
    std::optional<AugmentationOptions> guided = GuidedGuards(o, d, ctx, options);
    if (!guided) return std::nullopt;
    guards = *guided;
  }
  const AugmentationDecision decision =
      DecideAugmentation(o, matching, *best, ctx.frame->robot_pose, frames_since_last_view, guards);
  if (!decision.add) {
    spdlog::debug("augment: object {} not augmented: {}", o.id, decision.reason);
    return std::nullopt;
  }
  // The virtual gesture is the reconstituted polygon; its keypoints are this frame's features
  // inside it.
  std::vector<int> inside = KeypointsInPolygon(features, d.polygon);
  // Without tracking the camera keeps no keyframes, and the static-scene guard is off.
  if (ctx.tracks && options.augmentation.new_view_static_keyframes > 0 && !inside.empty()) {
    inside = WithoutStaticScene(o, d, std::move(inside), ctx, options);
  }
  if (static_cast<int>(inside.size()) < options.min_model_keypoints) {
    spdlog::debug("augment: object {} not augmented: {} keypoints left in the region (< {})", o.id,
                  inside.size(), options.min_model_keypoints);
    return std::nullopt;
  }
  const FeatureSet selected = SelectFeatures(features, inside);
  const View& source = o.views[d.view_index];
  ProposedView out;
  View& view = out.view;
  view = CutView(*ctx.frame, selected, *ctx.camera);
  view.id = o.next_view_id;
  view.from_user = false;
  view.gesture = d.polygon;
  view.teach_gesture_undistorted = Apply(d.frame_from_view, source.teach_gesture_undistorted);
  view.teach_from_view = source.teach_from_view * d.frame_from_view.inv();
  const Homography view_from_teach = view.teach_from_view.inv();
  view.scale_to_teach =
      LinearScale(view_from_teach, Centroid(o.views[0].teach_gesture_undistorted));
  if (!std::isfinite(view.scale_to_teach) || view.scale_to_teach <= 0) return std::nullopt;
  out.replace_view_index = decision.replace_view_index;
  out.reason = decision.reason;
  return out;
}

void ViewAddedOnCamera(CameraTracks* tracks, int64_t object_id) {
  if (tracks) tracks->motion_scale[object_id] = 1.0;
}

void RecordStaticKeyframe(CameraTracks* ct, const Frame& frame,
                          const std::vector<Detection>& detections, FeatureSet features,
                          const EngineOptions& options) {
  const int keep = options.augmentation.new_view_static_keyframes;
  if (ct == nullptr || keep <= 0) return;
  std::map<int64_t, Polygon> verified;
  for (const Detection& d : detections) {
    if (d.source == DetectionSource::kReacquired) verified[d.object_id] = d.polygon;
  }
  // In double: a client's timestamps are not bounded, and their difference could overflow.
  const double since_ns = ct->keyframes.empty() ? std::numeric_limits<double>::infinity()
                                                : static_cast<double>(frame.timestamp_ns) -
                                                      static_cast<double>(ct->keyframes.back().ns);
  if (since_ns < -options.track.max_gap_s * 1e9) {
    ct->keyframes.clear();  // the camera's clock went back: its earlier frames are not earlier
  }
  const double spacing_ns = options.augmentation.new_view_static_spacing_s * 1e9;
  if (!verified.empty() && (ct->keyframes.empty() || since_ns >= spacing_ns)) {
    ct->keyframes.push_back({frame.timestamp_ns, std::move(features), std::move(verified)});
    while (static_cast<int>(ct->keyframes.size()) > keep) ct->keyframes.pop_front();
  }
}

}  // namespace reacq
