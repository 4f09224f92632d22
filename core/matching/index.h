// A shared index over the descriptors of every view of every model, so that matching a frame
// costs close to the frame's own feature extraction however many views the database holds
// (issue 6; the paper's Sec. 5 names a vocabulary tree, Nister & Stewenius 2006, as the way out).
//
// The index answers the engine's matching rule (MatchExhaustive: for each view feature the most
// similar frame feature, kept when similarity >= s_min and, with the ratio test on, clearly better
// than the second best) but compares each view feature only with the frame features that fall in
// the same or a nearby leaf of a hierarchical k-means tree over unit descriptors. Below
// `min_descriptors` (or with `exhaustive` set) it compares everything: exactly MatchExhaustive.
//
// The index keeps a reference (cv::Mat header) to each view's 8-bit descriptor matrix (for the
// exhaustive search and retraining) and, once trained, a copy of every descriptor in its leaf's
// block plus 8 bytes (inverse norm and id): 136 bytes per feature.
//
// With `rematch` (the default) the index only shortlists views: each shortlisted view is matched
// again exhaustively (MatchExhaustiveU8, the rule on the 8-bit descriptors, against every frame
// feature), so the correspondences of a kept view are exactly the rule's, whatever else the
// database holds. The exhaustive search below `min_descriptors` is the same MatchExhaustiveU8.
//
// Matching a frame: each frame feature descends the tree to its `leaves_checked` nearest leaves;
// the frame features are bucketed by leaf; then each leaf's block is scanned once against its
// bucket, giving every view feature of the leaf its best and second-best frame feature among
// those that reached the leaf. Leaves are scanned in parallel; the result does not depend on the
// number of threads.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "core/common/status.h"
#include "core/matching/matcher.h"

namespace reacq {

struct IndexOptions {
  bool exhaustive = false;     // compare every view feature with every frame feature
  int branching = 16;          // children per tree node
  int depth = 3;               // at most this many levels (branching^depth leaves); fewer when
                               // the database is small (about 64 descriptors per leaf or fewer)
  int leaves_checked = 3;      // leaves visited per frame feature (best-bin-first)
  int min_descriptors = 2000;  // below this many indexed descriptors, search exhaustively
  // The index as a shortlist (ALGORITHM.md, "Many objects, one frame"): the views with at least
  // `shortlist_min_matches` index correspondences are ranked by the share of their features that
  // found one, and matched again by the exact rule against every frame feature, in that order,
  // while the exact work (view features x frame features, summed) stays within
  // `rematch_budget_pairs` (the first-ranked view is rematched even when it alone exceeds the
  // budget; 0 = no rematch at all); so a kept view gets exactly the correspondences it would get
  // alone. Views past the budget keep the index's own correspondences (and need min_matches).
  bool rematch = true;
  // Views of the objects the caller names first (Match's `first`: the engine names the objects
  // followed on the frame's camera, a track or a verified detection within track_max_gap_s) are
  // matched by the exact rule before the ranked shortlist, every view of them, within the same
  // budget: a weak true view of an object seen a moment ago is not ranked out by a crowd.
  bool rematch_followed = true;
  int shortlist_min_matches = 1;
  int64_t rematch_budget_pairs = 10000000;
  // Coarse to fine past the budget (MatchGlobally, issue 33): of an object's views that keep the
  // index's correspondences, the best-ranked is verified first, and the others only when a view
  // of that object was verified in that first pass (with every exact view, and every view of a
  // followed object). At 10,000 views most candidates are chance views of objects not in the
  // frame, ten views each: RANSAC on 8,660 views per frame becomes about 2,000.
  bool past_budget_by_object = true;
  int training_sample = 50000;  // descriptors sampled to train the tree
  int kmeans_iterations = 8;
  uint64_t seed = 0;
  Status Check() const;
};

// What one Match cost, by step (wall time, ms), for reacq-bench's per-stage figures.
struct IndexMatchStats {
  double query_ms = 0.0;    // the index's own search (or the exhaustive search when untrained)
  double rematch_ms = 0.0;  // the exact rule on the shortlist (IndexOptions::rematch)
  int shortlisted = 0;      // views nominated by the index (with the followed objects' views)
  int rematched = 0;        // of them, matched again by the exact rule
};

struct ViewMatches {
  int64_t object_id = 0;
  int64_t view_id = 0;
  std::vector<Correspondence> correspondences;  // view_index = row in the view's descriptors
  // False for a view past the rematch budget, whose correspondences are the index's own; then
  // `rank` is its place among those views (0 = the best-ranked).
  bool exact = true;
  int rank = 0;
};

class DescriptorIndex {
 public:
  explicit DescriptorIndex(const IndexOptions& options);
  ~DescriptorIndex();

  // `descriptors_u8`: N x 128 CV_8U, shared (not copied); it must not be modified afterwards.
  void AddView(int64_t object_id, int64_t view_id, const cv::Mat& descriptors_u8);
  // Between BeginBulkLoad and EndBulkLoad, AddView does not retrain the tree as the database
  // grows; EndBulkLoad trains it once for everything added (loading a stored database).
  void BeginBulkLoad();
  void EndBulkLoad();
  void RemoveView(int64_t object_id, int64_t view_id);
  void RemoveObject(int64_t object_id);

  // Correspondences of every view with at least `min_matches` of them, ordered by (object, view).
  // `frame_u8` are the frame's 8-bit descriptors. Safe to call from several threads at once (not
  // concurrently with Add/Remove, which the engine serialises).
  // `first`: object ids (any order) whose views are rematched first
  // (IndexOptions::rematch_followed). `stats`, when given, receives what the call cost by step.
  std::vector<ViewMatches> Match(const cv::Mat& frame_u8, const MatchOptions& options,
                                 int min_matches, const std::vector<int64_t>& first = {},
                                 IndexMatchStats* stats = nullptr) const;

  size_t num_views() const { return slots_.size() - free_slots_; }
  size_t num_descriptors() const { return num_descriptors_; }
  bool trained() const { return !centres_.empty(); }
  // Bytes held by the index itself (not the shared descriptors).
  size_t MemoryBytes() const;
  // Tests only: the next global feature id handed out, to reach the end of the 32-bit id space
  // without adding 2^32 descriptors.
  void SetNextIdForTesting(uint32_t next_id) { next_base_ = next_id; }
  size_t num_slots() const { return slots_.size(); }  // live and dead, for tests

 private:
  struct Slot;
  struct Leaf;
  void MaybeRetrain();
  void Train();
  // Renumbers the live slots' global ids densely from 0 (rewriting the leaves' ids) and drops the
  // dead slots. Called when the next view's ids would not fit in 32 bits, or when dead slots
  // outnumber live ones: the ids grow with every added view, and a full model under constant
  // augmentation replaces views forever without the database growing enough to retrain.
  void CompactIds();
  // Appends the slot's rows to the leaves' blocks (the tree must be trained).
  void AssignSlot(uint32_t slot_index, const std::vector<int>& leaf_of_row);
  std::vector<int> LeavesOfRows(const cv::Mat& descriptors_u8) const;
  // The leaves nearest to a unit descriptor, best first (best-bin-first descent).
  void NearestLeaves(const float* unit_descriptor, int count, std::vector<int>* leaves) const;
  int NearestLeaf(const float* unit_descriptor) const;
  // The exact rule on a shortlist of views (see IndexOptions::rematch); `slots[i]` is the slot of
  // `shortlist[i]`; the live views of the objects in `first` go first, shortlisted or not.
  std::vector<ViewMatches> Rematch(std::vector<ViewMatches> shortlist,
                                   std::vector<const Slot*> slots, const cv::Mat& frame_u8,
                                   const MatchOptions& options, int min_matches,
                                   const std::vector<int64_t>& first, IndexMatchStats* stats) const;
  std::vector<ViewMatches> MatchExhaustiveAll(const cv::Mat& frame_u8, const MatchOptions& options,
                                              int min_matches) const;

  IndexOptions options_;
  std::vector<std::unique_ptr<Slot>> slots_;
  size_t free_slots_ = 0;
  size_t num_descriptors_ = 0;
  size_t trained_at_ = 0;  // num_descriptors_ when last trained
  bool bulk_loading_ = false;
  uint32_t next_base_ = 0;  // global feature ids handed out so far
  // Tree: node n has a unit centre (row n of centres_; the root's is unused) and children
  // [first_child_[n], first_child_[n] + num_children_[n]); a leaf has no children and an id.
  cv::Mat centres_;
  std::vector<int> first_child_;
  std::vector<int> num_children_;
  std::vector<int> leaf_of_node_;  // -1 for inner nodes
  // Inverted file: per leaf, a contiguous copy of its descriptors (so that a frame reads each
  // leaf once, sequentially) with their inverse norms and global ids (slot base + row).
  std::vector<Leaf> leaves_;
};

}  // namespace reacq
