// Stage 5 of Detect: multiple-view reasoning (matching_stages.h).
#include "core/engine/matching_stages.h"

namespace reacq {

std::vector<Detection> ReasonOverViews(const ObjectRegistry& registry,
                                       std::vector<std::optional<ViewHypothesis>> global,
                                       std::vector<std::optional<ViewHypothesis>> guided,
                                       const ReasoningOptions& options,
                                       std::vector<ViewHypothesis>* hypotheses,
                                       std::map<int64_t, Detection>* global_of_guided) {
  // One hypothesis per view: the global one unless the guided one has more inliers.
  std::map<std::pair<int64_t, int64_t>, ViewHypothesis> per_view;
  std::map<std::pair<int64_t, int64_t>, ViewHypothesis> global_per_view;
  auto keep = [&](std::optional<ViewHypothesis>& h) {
    if (!h) return;
    if (!h->guided) global_per_view.emplace(std::make_pair(h->object_id, h->view_id), *h);
    const auto key = std::make_pair(h->object_id, h->view_id);
    auto it = per_view.find(key);
    if (it == per_view.end() || h->num_inliers > it->second.num_inliers) {
      per_view[key] = std::move(*h);
    }
  };
  for (auto& h : global) keep(h);
  for (auto& h : guided) keep(h);
  for (auto& [key, h] : per_view) hypotheses->push_back(std::move(h));

  auto to_detection = [&](const ViewHypothesis& h) {
    const Object& o = *registry.Find(h.object_id);
    const View& view = o.views[h.view_index];
    Detection d;
    d.object_id = h.object_id;
    d.name = o.name;
    d.confidence = h.confidence;
    d.polygon = h.polygon;
    d.frame_from_view = h.frame_from_view;
    d.frame_from_teach = h.frame_from_view * view.teach_from_view.inv();
    d.view_id = h.view_id;
    d.view_index = h.view_index;
    d.num_inliers = h.num_inliers;
    d.num_matches = h.num_matches;
    d.guided = h.guided;
    d.anisotropy = h.anisotropy;
    return d;
  };
  std::vector<Detection> detections;
  for (const ViewHypothesis& h : BestPerModel(*hypotheses, options)) {
    detections.push_back(to_detection(h));
    if (h.guided && global_of_guided) {
      if (auto g = global_per_view.find({h.object_id, h.view_id}); g != global_per_view.end()) {
        (*global_of_guided)[h.object_id] = to_detection(g->second);
      }
    }
  }
  return detections;
}

}  // namespace reacq
