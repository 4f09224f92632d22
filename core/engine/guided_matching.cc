// Stage 4 of Detect: guided matching near the tracks' predictions (matching_stages.h).
#include <opencv2/core/utility.hpp>

#include "core/engine/matching_stages.h"
#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"
#include "core/matching/guided.h"

namespace reacq {

std::vector<std::optional<ViewHypothesis>> MatchNearTracks(
    const ObjectRegistry& registry, const std::map<int64_t, TrackPrediction>& predictions,
    const FeatureSet& features, const std::vector<cv::Point2d>& frame_undistorted,
    const Verifier& verify, const EngineOptions& options) {
  const TrackOptions& topt = options.track;
  std::vector<std::optional<ViewHypothesis>> out;
  std::vector<std::pair<int64_t, int>> jobs;  // (object, view index)
  if (topt.guided) {
    for (const auto& [id, p] : predictions) {
      if (!p.geometry_ok) continue;
      const Object* o = registry.Find(id);
      if (o == nullptr) continue;
      for (int vi = 0; vi < static_cast<int>(o->views.size()); ++vi) {
        if (o->views[vi].num_keypoints() >= options.min_correspondences) jobs.emplace_back(id, vi);
      }
    }
  }
  out.resize(jobs.size());
  if (!jobs.empty()) {
    const FrameGrid grid(frame_undistorted, features.descriptors, topt.guided_radius_px);
    GuidedMatchOptions gopt;
    gopt.radius_px = topt.guided_radius_px;
    gopt.min_similarity = topt.guided_min_similarity;
    gopt.max_distance_ratio = topt.guided_max_distance_ratio;
    cv::parallel_for_(cv::Range(0, static_cast<int>(jobs.size())), [&](const cv::Range& r) {
      for (int gi = r.start; gi < r.end; ++gi) {
        const auto [id, vi] = jobs[gi];
        const Object& o = *registry.Find(id);
        const View& view = o.views[vi];
        const TrackPrediction& prediction = predictions.at(id);
        const Homography frame_from_view = prediction.frame_from_teach * view.teach_from_view;
        const std::vector<Correspondence> near = MatchGuided(
            view.descriptors, Apply(frame_from_view, view.points_undistorted), grid, gopt);
        const bool long_step = prediction.step_s > kGuidedLongStepS;
        std::optional<ViewHypothesis> h = verify(o, vi, near, true, long_step);
        // A confirmation of the prediction, or nothing.
        if (!h || HullIoU(h->polygon, prediction.polygon) < topt.guided_min_iou) continue;
        if (topt.guided_refine_radius_px > 0) {
          GuidedMatchOptions fine = gopt;
          fine.radius_px = topt.guided_refine_radius_px;
          fine.min_similarity = topt.guided_refine_similarity;
          std::optional<ViewHypothesis> refined =
              verify(o, vi,
                     MatchGuided(view.descriptors,
                                 Apply(h->frame_from_view, view.points_undistorted), grid, fine),
                     true, long_step);
          if (refined && refined->num_inliers > h->num_inliers &&
              HullIoU(refined->polygon, prediction.polygon) >= topt.guided_min_iou) {
            h = std::move(refined);
          }
        }
        out[gi] = std::move(h);
      }
    });
  }
  return out;
}

}  // namespace reacq
