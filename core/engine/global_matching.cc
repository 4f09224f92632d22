// Stage 3 of Detect: global matching (matching_stages.h).
#include <opencv2/core/utility.hpp>

#include "core/engine/matching_stages.h"

namespace reacq {

std::vector<std::optional<ViewHypothesis>> MatchGlobally(const ObjectRegistry& registry,
                                                         const FeatureSet& features,
                                                         const std::vector<int64_t>& followed,
                                                         const Verifier& verify,
                                                         const EngineOptions& options) {
  const std::vector<ViewMatches> candidates = registry.index().Match(
      features.descriptors, options.matching, options.min_correspondences, followed);
  std::vector<std::optional<ViewHypothesis>> results(candidates.size());
  cv::parallel_for_(cv::Range(0, static_cast<int>(candidates.size())), [&](const cv::Range& r) {
    for (int ci = r.start; ci < r.end; ++ci) {
      const ViewMatches& vm = candidates[ci];
      const Object* o = registry.Find(vm.object_id);
      if (o == nullptr) continue;
      int vi = -1;
      for (size_t k = 0; k < o->views.size(); ++k) {
        if (o->views[k].id == vm.view_id) vi = static_cast<int>(k);
      }
      if (vi < 0) continue;
      results[ci] = verify(*o, vi, vm.correspondences, false);
    }
  });
  return results;
}

}  // namespace reacq
