// Stage 3 of Detect: global matching (matching_stages.h).
#include <algorithm>
#include <chrono>
#include <map>
#include <opencv2/core/utility.hpp>
#include <set>

#include "core/engine/matching_stages.h"

namespace reacq {

std::vector<std::optional<ViewHypothesis>> MatchGlobally(const ObjectRegistry& registry,
                                                         const FeatureSet& features,
                                                         const std::vector<int64_t>& followed,
                                                         const Verifier& verify,
                                                         const EngineOptions& options,
                                                         GlobalMatchStats* stats) {
  GlobalMatchStats local;
  GlobalMatchStats& st = stats != nullptr ? *stats : local;
  const std::vector<ViewMatches> candidates = registry.index().Match(
      features.descriptors, options.matching, options.min_correspondences, followed, &st.index);
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::optional<ViewHypothesis>> results(candidates.size());
  // The candidates verified, in one pass or (IndexOptions::past_budget_by_object) two: first
  // every exact view, every view of a followed object and each other object's best-ranked view
  // past the budget, then the other views past the budget of the objects that have a
  // hypothesis.
  std::vector<int> pass;
  std::vector<int> later;
  if (options.index.past_budget_by_object) {
    std::map<int64_t, int> best_rank;  // object -> its best rank past the budget
    for (const ViewMatches& vm : candidates) {
      if (vm.exact) continue;
      auto [it, inserted] = best_rank.emplace(vm.object_id, vm.rank);
      if (!inserted) it->second = std::min(it->second, vm.rank);
    }
    const std::set<int64_t> named(followed.begin(), followed.end());
    for (int ci = 0; ci < static_cast<int>(candidates.size()); ++ci) {
      const ViewMatches& vm = candidates[ci];
      const bool now =
          vm.exact || best_rank.at(vm.object_id) == vm.rank || named.count(vm.object_id) > 0;
      (now ? pass : later).push_back(ci);
    }
  } else {
    pass.resize(candidates.size());
    for (int ci = 0; ci < static_cast<int>(candidates.size()); ++ci) pass[ci] = ci;
  }
  auto verify_all = [&](const std::vector<int>& list) {
    cv::parallel_for_(cv::Range(0, static_cast<int>(list.size())), [&](const cv::Range& r) {
      for (int li = r.start; li < r.end; ++li) {
        const int ci = list[li];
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
  };
  verify_all(pass);
  if (!later.empty()) {
    std::set<int64_t> found;
    for (int ci : pass) {
      if (results[ci]) found.insert(candidates[ci].object_id);
    }
    std::vector<int> next;
    for (int ci : later) {
      if (found.count(candidates[ci].object_id) > 0) next.push_back(ci);
    }
    verify_all(next);
    st.candidates = static_cast<int>(pass.size() + next.size());
  } else {
    st.candidates = static_cast<int>(pass.size());
  }
  st.verify_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return results;
}

}  // namespace reacq
