#include "core/matching/index.h"

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <opencv2/core/utility.hpp>

#include "core/features/features.h"
#include "core/matching/simd.h"

namespace reacq {

Status IndexOptions::Check() const {
  if (branching < 2 || branching > 256) {
    return InvalidArgument("index.branching = " + std::to_string(branching) +
                           " must be in [2, 256]");
  }
  if (depth < 1 || depth > 6) {
    return InvalidArgument("index.depth = " + std::to_string(depth) + " must be in [1, 6]");
  }
  if (leaves_checked < 1) {
    return InvalidArgument("index.leaves_checked = " + std::to_string(leaves_checked) +
                           " must be >= 1");
  }
  if (shortlist_min_matches < 1 || rematch_budget_pairs < 0) {
    return InvalidArgument(
        "index: shortlist_min_matches >= 1 and rematch_budget_pairs >= 0 are required");
  }
  if (min_descriptors < 0 || training_sample < branching || kmeans_iterations < 1) {
    return InvalidArgument(
        "index: min_descriptors >= 0, training_sample >= branching and "
        "kmeans_iterations >= 1 are required");
  }
  return Status::Ok();
}

struct DescriptorIndex::Slot {
  int64_t object_id = 0;
  int64_t view_id = 0;
  bool alive = false;
  cv::Mat descriptors;  // shared with the view
  uint32_t base = 0;    // global id of row 0
};

struct DescriptorIndex::Leaf {
  std::vector<uint8_t> descriptors;  // rows x 128, contiguous
  std::vector<float> inv_norm;       // 1 / L2 norm per row (0 for a zero row)
  std::vector<uint32_t> id;          // global id (slot base + row in the view)
  size_t size() const { return id.size(); }
};

namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

class SplitMix64 {
 public:
  explicit SplitMix64(uint64_t seed) : state_(seed) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }

 private:
  uint64_t state_;
};

float InverseNorm(const uint8_t* p) { return InverseNormU8(p); }

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

std::vector<float> InverseNorms(const cv::Mat& d) {
  std::vector<float> out(d.rows);
  for (int r = 0; r < d.rows; ++r) out[r] = InverseNorm(d.ptr<uint8_t>(r));
  return out;
}

void UnitRow(const uint8_t* p, float inv_norm, float* q) {
  for (int k = 0; k < kDescriptorSize; ++k) q[k] = p[k] * inv_norm;
}

}  // namespace

DescriptorIndex::DescriptorIndex(const IndexOptions& options) : options_(options) {}
DescriptorIndex::~DescriptorIndex() = default;

size_t DescriptorIndex::MemoryBytes() const {
  size_t bytes = centres_.total() * centres_.elemSize();
  bytes += slots_.capacity() * sizeof(slots_[0]) + slots_.size() * sizeof(Slot);
  for (const Leaf& l : leaves_) {
    bytes += sizeof(Leaf) + l.descriptors.capacity() + l.inv_norm.capacity() * sizeof(float) +
             l.id.capacity() * sizeof(uint32_t);
  }
  return bytes;
}

void DescriptorIndex::AddView(int64_t object_id, int64_t view_id, const cv::Mat& descriptors_u8) {
  CV_Assert(descriptors_u8.empty() ||
            (descriptors_u8.type() == CV_8U && descriptors_u8.cols == kDescriptorSize));
  auto slot = std::make_unique<Slot>();
  slot->object_id = object_id;
  slot->view_id = view_id;
  slot->alive = true;
  slot->descriptors = descriptors_u8;
  const uint32_t rows = static_cast<uint32_t>(descriptors_u8.rows);
  if (next_base_ > std::numeric_limits<uint32_t>::max() - rows ||
      (free_slots_ > 64 && 2 * free_slots_ > slots_.size())) {
    CompactIds();
  }
  // Live descriptors fill at most a few GB, far from 2^32 ids.
  CV_Assert(next_base_ <= std::numeric_limits<uint32_t>::max() - rows);
  slot->base = next_base_;
  next_base_ += static_cast<uint32_t>(descriptors_u8.rows);
  num_descriptors_ += descriptors_u8.rows;
  slots_.push_back(std::move(slot));
  if (trained()) {
    AssignSlot(static_cast<uint32_t>(slots_.size() - 1), LeavesOfRows(descriptors_u8));
  }
  MaybeRetrain();
}

void DescriptorIndex::CompactIds() {
  // slots_ is in increasing base order (bases are handed out in order, and kept in order here).
  std::vector<uint32_t> old_base, new_base;
  std::vector<std::unique_ptr<Slot>> alive;
  uint32_t next = 0;
  for (auto& s : slots_) {
    if (!s->alive) continue;
    old_base.push_back(s->base);
    new_base.push_back(next);
    s->base = next;
    next += static_cast<uint32_t>(s->descriptors.rows);
    alive.push_back(std::move(s));
  }
  // Leaves hold only live rows (RemoveView takes a view's rows out); a row's slot is the last one
  // whose old base is <= its id (an empty slot shares its base with the next one).
  for (Leaf& leaf : leaves_) {
    for (uint32_t& id : leaf.id) {
      const size_t k = static_cast<size_t>(std::upper_bound(old_base.begin(), old_base.end(), id) -
                                           old_base.begin()) -
                       1;
      id = new_base[k] + (id - old_base[k]);
    }
  }
  slots_ = std::move(alive);
  free_slots_ = 0;
  next_base_ = next;
}

void DescriptorIndex::BeginBulkLoad() { bulk_loading_ = true; }

void DescriptorIndex::EndBulkLoad() {
  bulk_loading_ = false;
  MaybeRetrain();
}

void DescriptorIndex::RemoveView(int64_t object_id, int64_t view_id) {
  for (auto& s : slots_) {
    if (!s->alive || s->object_id != object_id || s->view_id != view_id) continue;
    s->alive = false;
    num_descriptors_ -= s->descriptors.rows;
    if (trained()) {
      // The rows' leaves are found again by the same descent that placed them.
      std::vector<int> leaves = LeavesOfRows(s->descriptors);
      std::sort(leaves.begin(), leaves.end());
      leaves.erase(std::unique(leaves.begin(), leaves.end()), leaves.end());
      const uint32_t lo = s->base;
      const uint32_t hi = s->base + static_cast<uint32_t>(s->descriptors.rows);
      for (int l : leaves) {
        Leaf& leaf = leaves_[l];
        size_t out = 0;
        for (size_t i = 0; i < leaf.size(); ++i) {
          if (leaf.id[i] >= lo && leaf.id[i] < hi) continue;
          if (out != i) {
            std::copy_n(&leaf.descriptors[i * kDescriptorSize], kDescriptorSize,
                        &leaf.descriptors[out * kDescriptorSize]);
            leaf.inv_norm[out] = leaf.inv_norm[i];
            leaf.id[out] = leaf.id[i];
          }
          ++out;
        }
        leaf.descriptors.resize(out * kDescriptorSize);
        leaf.inv_norm.resize(out);
        leaf.id.resize(out);
      }
    }
    s->descriptors = cv::Mat();
    ++free_slots_;
  }
}

void DescriptorIndex::RemoveObject(int64_t object_id) {
  std::vector<int64_t> views;
  for (const auto& s : slots_) {
    if (s->alive && s->object_id == object_id) views.push_back(s->view_id);
  }
  for (int64_t v : views) RemoveView(object_id, v);
}

void DescriptorIndex::MaybeRetrain() {
  if (options_.exhaustive || bulk_loading_) return;
  if (num_descriptors_ < static_cast<size_t>(options_.min_descriptors)) return;
  // Retrain when the database has doubled since the last training, so that the tree keeps
  // fitting it (and gets deeper while it is small); the cost is amortised.
  if (trained() && num_descriptors_ < 2 * trained_at_) return;
  Train();
}

void DescriptorIndex::Train() {
  // Compact dead slots first so that ids stay dense.
  std::vector<std::unique_ptr<Slot>> alive;
  next_base_ = 0;
  for (auto& s : slots_) {
    if (!s->alive) continue;
    s->base = next_base_;
    next_base_ += static_cast<uint32_t>(s->descriptors.rows);
    alive.push_back(std::move(s));
  }
  slots_ = std::move(alive);
  free_slots_ = 0;

  // A deterministic, evenly strided sample of unit descriptors.
  const size_t total = num_descriptors_;
  const size_t sample_n = std::min(total, static_cast<size_t>(options_.training_sample));
  RowMatrix sample(static_cast<Eigen::Index>(sample_n), kDescriptorSize);
  {
    size_t g = 0, row = 0;
    const double step = static_cast<double>(total) / static_cast<double>(sample_n);
    double next = 0.0;
    for (const auto& s : slots_) {
      for (int r = 0; r < s->descriptors.rows && row < sample_n; ++r, ++g) {
        if (static_cast<double>(g) + 1e-9 < next) continue;
        const uint8_t* p = s->descriptors.ptr<uint8_t>(r);
        UnitRow(p, InverseNorm(p), sample.row(static_cast<Eigen::Index>(row)).data());
        ++row;
        next += step;
      }
    }
    sample.conservativeResize(static_cast<Eigen::Index>(row), kDescriptorSize);
  }

  // As deep as needed for about 64 descriptors per leaf, at most options_.depth levels.
  int depth = 1;
  double leaves_at_depth = options_.branching;
  while (depth < options_.depth && leaves_at_depth * 64.0 < static_cast<double>(total)) {
    ++depth;
    leaves_at_depth *= options_.branching;
  }

  // Hierarchical spherical k-means, breadth first.
  std::vector<std::vector<float>> centres;  // node centres
  first_child_.clear();
  num_children_.clear();
  leaf_of_node_.clear();
  centres.emplace_back(kDescriptorSize, 0.f);  // root
  first_child_.push_back(-1);
  num_children_.push_back(0);
  struct Task {
    int node;
    int level;
    std::vector<int> rows;
  };
  std::vector<Task> queue;
  {
    std::vector<int> all(static_cast<size_t>(sample.rows()));
    std::iota(all.begin(), all.end(), 0);
    queue.push_back({0, 0, std::move(all)});
  }
  SplitMix64 rng(options_.seed ^ 0xA5A5A5A5ull);
  const int k = options_.branching;
  for (size_t t = 0; t < queue.size(); ++t) {
    Task task = std::move(queue[t]);
    if (task.level >= depth || static_cast<int>(task.rows.size()) < 2 * k) continue;
    const int m = static_cast<int>(task.rows.size());
    RowMatrix pts(m, kDescriptorSize);
    for (int i = 0; i < m; ++i) pts.row(i) = sample.row(task.rows[i]);
    RowMatrix c(k, kDescriptorSize);
    for (int j = 0; j < k; ++j) {
      c.row(j) = pts.row(static_cast<Eigen::Index>(rng.Next() % static_cast<uint64_t>(m)));
    }
    std::vector<int> assign(m, 0);
    for (int it = 0; it < options_.kmeans_iterations; ++it) {
      const RowMatrix dots = pts * c.transpose();
      for (int i = 0; i < m; ++i) {
        Eigen::Index best;
        dots.row(i).maxCoeff(&best);
        assign[i] = static_cast<int>(best);
      }
      RowMatrix sum = RowMatrix::Zero(k, kDescriptorSize);
      std::vector<int> count(k, 0);
      for (int i = 0; i < m; ++i) {
        sum.row(assign[i]) += pts.row(i);
        ++count[assign[i]];
      }
      for (int j = 0; j < k; ++j) {
        if (count[j] == 0) {
          c.row(j) = pts.row(static_cast<Eigen::Index>(rng.Next() % static_cast<uint64_t>(m)));
        } else {
          const float n = sum.row(j).norm();
          c.row(j) = n > 0 ? RowMatrix(sum.row(j) / n) : RowMatrix(sum.row(j));
        }
      }
    }
    std::vector<std::vector<int>> parts(k);
    for (int i = 0; i < m; ++i) parts[assign[i]].push_back(task.rows[i]);
    first_child_[task.node] = static_cast<int>(centres.size());
    num_children_[task.node] = k;
    for (int j = 0; j < k; ++j) {
      const int node = static_cast<int>(centres.size());
      centres.emplace_back(c.row(j).data(), c.row(j).data() + kDescriptorSize);
      first_child_.push_back(-1);
      num_children_.push_back(0);
      queue.push_back({node, task.level + 1, std::move(parts[j])});
    }
  }
  centres_ = cv::Mat(static_cast<int>(centres.size()), kDescriptorSize, CV_32F);
  for (size_t n = 0; n < centres.size(); ++n) {
    std::copy(centres[n].begin(), centres[n].end(), centres_.ptr<float>(static_cast<int>(n)));
  }
  leaf_of_node_.assign(centres.size(), -1);
  int leaves = 0;
  for (size_t n = 0; n < centres.size(); ++n) {
    if (first_child_[n] < 0) leaf_of_node_[n] = leaves++;
  }
  leaves_.assign(static_cast<size_t>(leaves), Leaf());
  // The descent of every row in parallel, then the blocks filled in slot order (deterministic).
  std::vector<std::vector<int>> leaf_of_row(slots_.size());
  cv::parallel_for_(cv::Range(0, static_cast<int>(slots_.size())), [&](const cv::Range& r) {
    for (int i = r.start; i < r.end; ++i) leaf_of_row[i] = LeavesOfRows(slots_[i]->descriptors);
  });
  for (size_t i = 0; i < slots_.size(); ++i) AssignSlot(static_cast<uint32_t>(i), leaf_of_row[i]);
  for (Leaf& l : leaves_) {
    l.descriptors.shrink_to_fit();
    l.inv_norm.shrink_to_fit();
    l.id.shrink_to_fit();
  }
  trained_at_ = num_descriptors_;
}

int DescriptorIndex::NearestLeaf(const float* q) const {
  int node = 0;
  while (first_child_[node] >= 0) {
    int best = first_child_[node];
    float best_dot = -2.f;
    for (int c = first_child_[node]; c < first_child_[node] + num_children_[node]; ++c) {
      const float d = simd::DotF32(centres_.ptr<float>(c), q, kDescriptorSize);
      if (d > best_dot) {
        best_dot = d;
        best = c;
      }
    }
    node = best;
  }
  return leaf_of_node_[node];
}

namespace {

// The tree as NearestLeaves reads it.
struct TreeView {
  const cv::Mat& centres;
  const std::vector<int>& first_child;
  const std::vector<int>& num_children;
  const std::vector<int>& leaf_of_node;
};

// Best-bin-first: branches not taken wait in a heap ordered by their centre's similarity. `Dot`
// is simd::DotF32 or its bit-identical AVX form, so the leaves are the same either way.
template <float (*Dot)(const float*, const float*, int)>
inline __attribute__((always_inline)) void NearestLeavesOf(const TreeView& tree, const float* q,
                                                           int count, std::vector<int>* leaves) {
  leaves->clear();
  thread_local std::vector<std::pair<float, int>> pending;
  pending.clear();
  pending.push_back({2.f, 0});
  while (!pending.empty() && static_cast<int>(leaves->size()) < count) {
    std::pop_heap(pending.begin(), pending.end());
    int node = pending.back().second;
    pending.pop_back();
    while (tree.first_child[node] >= 0) {
      int best = -1;
      float best_dot = -2.f;
      for (int c = tree.first_child[node]; c < tree.first_child[node] + tree.num_children[node];
           ++c) {
        const float d = Dot(tree.centres.ptr<float>(c), q, kDescriptorSize);
        if (d > best_dot) {
          if (best >= 0) {
            pending.push_back({best_dot, best});
            std::push_heap(pending.begin(), pending.end());
          }
          best_dot = d;
          best = c;
        } else {
          pending.push_back({d, c});
          std::push_heap(pending.begin(), pending.end());
        }
      }
      node = best;
    }
    leaves->push_back(tree.leaf_of_node[node]);
  }
}

void NearestLeavesSse(const TreeView& tree, const float* q, int count, std::vector<int>* leaves) {
  NearestLeavesOf<simd::DotF32>(tree, q, count, leaves);
}

#if defined(__x86_64__)
__attribute__((target("avx"))) void NearestLeavesAvx(const TreeView& tree, const float* q,
                                                     int count, std::vector<int>* leaves) {
  NearestLeavesOf<simd::DotF32Avx>(tree, q, count, leaves);
}
#endif

}  // namespace

void DescriptorIndex::NearestLeaves(const float* q, int count, std::vector<int>* leaves) const {
  const TreeView tree{centres_, first_child_, num_children_, leaf_of_node_};
#if defined(__x86_64__)
  if (simd::CpuHasAvx()) {
    NearestLeavesAvx(tree, q, count, leaves);
    return;
  }
#endif
  NearestLeavesSse(tree, q, count, leaves);
}

std::vector<int> DescriptorIndex::LeavesOfRows(const cv::Mat& descriptors_u8) const {
  std::vector<int> out(static_cast<size_t>(descriptors_u8.rows));
  float q[kDescriptorSize];
  for (int r = 0; r < descriptors_u8.rows; ++r) {
    const uint8_t* p = descriptors_u8.ptr<uint8_t>(r);
    UnitRow(p, InverseNorm(p), q);
    out[r] = NearestLeaf(q);
  }
  return out;
}

void DescriptorIndex::AssignSlot(uint32_t slot_index, const std::vector<int>& leaf_of_row) {
  const Slot& slot = *slots_[slot_index];
  for (int r = 0; r < slot.descriptors.rows; ++r) {
    Leaf& leaf = leaves_[leaf_of_row[r]];
    const uint8_t* p = slot.descriptors.ptr<uint8_t>(r);
    leaf.descriptors.insert(leaf.descriptors.end(), p, p + kDescriptorSize);
    leaf.inv_norm.push_back(InverseNorm(p));
    leaf.id.push_back(slot.base + static_cast<uint32_t>(r));
  }
}

std::vector<ViewMatches> DescriptorIndex::MatchExhaustiveAll(const cv::Mat& frame_u8,
                                                             const MatchOptions& options,
                                                             int min_matches) const {
  std::vector<ViewMatches> out;
  const ExactFrame frame(frame_u8);
  for (const auto& s : slots_) {
    if (!s->alive) continue;
    ViewMatches vm{s->object_id, s->view_id, MatchExhaustiveU8(s->descriptors, frame, options)};
    if (static_cast<int>(vm.correspondences.size()) >= min_matches) out.push_back(std::move(vm));
  }
  return out;
}

namespace {

struct Found {
  uint32_t id;  // global id of the view feature
  int frame;
  float similarity;
};

}  // namespace

std::vector<ViewMatches> DescriptorIndex::Match(const cv::Mat& frame_u8,
                                                const MatchOptions& options, int min_matches,
                                                const std::vector<int64_t>& first,
                                                IndexMatchStats* stats) const {
  std::vector<ViewMatches> out;
  IndexMatchStats local;
  IndexMatchStats& st = stats != nullptr ? *stats : local;
  st = IndexMatchStats();
  if (frame_u8.rows == 0) return out;
  const auto t0 = std::chrono::steady_clock::now();
  if (options_.exhaustive || !trained()) {
    out = MatchExhaustiveAll(frame_u8, options, min_matches);
    st.query_ms = MsSince(t0);
  } else {
    CV_Assert(frame_u8.type() == CV_8U && frame_u8.cols == kDescriptorSize);
    // With rematch the index only nominates views: a lower bar, the exact rule decides.
    const int keep_at =
        options_.rematch ? std::min(min_matches, options_.shortlist_min_matches) : min_matches;
    const int nf = frame_u8.rows;
    const int per = options_.leaves_checked;
    const std::vector<float> frame_inv = InverseNorms(frame_u8);

    // 1. Each frame feature's nearest leaves (-1 where it has fewer or is a zero descriptor).
    std::vector<int> probe(static_cast<size_t>(nf) * per, -1);
    cv::parallel_for_(cv::Range(0, nf), [&](const cv::Range& r) {
      float q[kDescriptorSize];
      std::vector<int> leaves;
      for (int f = r.start; f < r.end; ++f) {
        if (frame_inv[f] == 0.f) continue;
        UnitRow(frame_u8.ptr<uint8_t>(f), frame_inv[f], q);
        NearestLeaves(q, per, &leaves);
        std::copy(leaves.begin(), leaves.end(), probe.begin() + static_cast<ptrdiff_t>(f) * per);
      }
    });

    // 2. Bucket the frame features by leaf (counting sort; ascending frame index in a bucket).
    const size_t num_leaves = leaves_.size();
    std::vector<int> start(num_leaves + 1, 0);
    for (int l : probe) {
      if (l >= 0) ++start[l + 1];
    }
    for (size_t l = 0; l < num_leaves; ++l) start[l + 1] += start[l];
    std::vector<int> bucket(static_cast<size_t>(start[num_leaves]));
    {
      std::vector<int> fill(start.begin(), start.end() - 1);
      for (size_t i = 0; i < probe.size(); ++i) {
        if (probe[i] >= 0) bucket[fill[probe[i]]++] = static_cast<int>(i / per);
      }
    }

    // 3. Scan each leaf once against its bucket: the view features' best and second best frame
    // features, with the exhaustive rule's thresholds. Fixed chunks of leaves, merged in order.
    const float s_min = static_cast<float>(options.min_similarity);
    constexpr int kChunks = 64;
    std::vector<std::vector<Found>> found(kChunks);
    cv::parallel_for_(cv::Range(0, kChunks), [&](const cv::Range& r) {
      std::vector<int16_t> bucket_rows;  // the bucket's frame rows, widened
      std::vector<int32_t> dots;         // leaf row i's dot with bucket row b at i * nb + b
      for (int c = r.start; c < r.end; ++c) {
        const size_t l0 = num_leaves * c / kChunks;
        const size_t l1 = num_leaves * (c + 1) / kChunks;
        for (size_t l = l0; l < l1; ++l) {
          const int b0 = start[l], b1 = start[l + 1];
          const Leaf& leaf = leaves_[l];
          if (b0 == b1 || leaf.size() == 0) continue;
          const int nb = b1 - b0;
          bucket_rows.resize(static_cast<size_t>(nb) * kDescriptorSize);
          for (int b = 0; b < nb; ++b) {
            const uint8_t* p = frame_u8.ptr<uint8_t>(bucket[b0 + b]);
            std::copy(p, p + kDescriptorSize, bucket_rows.begin() + b * kDescriptorSize);
          }
          dots.resize(leaf.size() * nb);
          DotsU8(leaf.descriptors.data(), static_cast<int>(leaf.size()), bucket_rows.data(), nb,
                 dots.data());
          for (size_t i = 0; i < leaf.size(); ++i) {
            const float vin = leaf.inv_norm[i];
            const int32_t* d = dots.data() + i * nb;
            float s1 = -2.f, s2 = -2.f;
            int best = -1;
            for (int b = b0; b < b1; ++b) {
              const int f = bucket[b];
              const float sim = static_cast<float>(d[b - b0]) * frame_inv[f] * vin;
              if (sim > s1) {
                s2 = s1;
                s1 = sim;
                best = f;
              } else if (sim > s2) {
                s2 = sim;
              }
            }
            if (best < 0 || s1 < s_min) continue;
            if (!PassesRatioTest(s1, s2, s2 > -2.f, options.max_distance_ratio)) continue;
            found[c].push_back({leaf.id[i], best, s1});
          }
        }
      }
    });

    // 4. Group by view, in view-feature order.
    std::vector<Found> all;
    for (auto& f : found) all.insert(all.end(), f.begin(), f.end());
    std::sort(all.begin(), all.end(), [](const Found& a, const Found& b) { return a.id < b.id; });
    std::vector<const Slot*> out_slots;  // the slot of each entry of `out`
    size_t slot_cursor = 0;
    size_t i = 0;
    while (i < all.size()) {
      while (slot_cursor + 1 < slots_.size() &&
             slots_[slot_cursor]->base +
                     static_cast<uint32_t>(slots_[slot_cursor]->descriptors.rows) <=
                 all[i].id) {
        ++slot_cursor;
      }
      const Slot& s = *slots_[slot_cursor];
      const uint32_t end = s.base + static_cast<uint32_t>(s.descriptors.rows);
      size_t j = i;
      while (j < all.size() && all[j].id < end) ++j;
      if (j == i) {  // not a live slot's row (cannot happen: removed rows leave the leaves)
        ++i;
        continue;
      }
      if (s.alive && static_cast<int>(j - i) >= keep_at) {
        ViewMatches vm{s.object_id, s.view_id, {}};
        vm.correspondences.reserve(j - i);
        for (size_t k = i; k < j; ++k) {
          vm.correspondences.push_back(
              {static_cast<int>(all[k].id - s.base), all[k].frame, all[k].similarity});
        }
        out.push_back(std::move(vm));
        out_slots.push_back(&s);
      }
      i = j;
    }
    st.query_ms = MsSince(t0);
    st.shortlisted = static_cast<int>(out.size());
    if (options_.rematch) {
      const auto t1 = std::chrono::steady_clock::now();
      out =
          Rematch(std::move(out), std::move(out_slots), frame_u8, options, min_matches, first, &st);
      st.rematch_ms = MsSince(t1);
    }
  }
  std::sort(out.begin(), out.end(), [](const ViewMatches& a, const ViewMatches& b) {
    return a.object_id != b.object_id ? a.object_id < b.object_id : a.view_id < b.view_id;
  });
  return out;
}

std::vector<ViewMatches> DescriptorIndex::Rematch(std::vector<ViewMatches> shortlist,
                                                  std::vector<const Slot*> slots,
                                                  const cv::Mat& frame_u8,
                                                  const MatchOptions& options, int min_matches,
                                                  const std::vector<int64_t>& first,
                                                  IndexMatchStats* stats) const {
  // The views of the objects named first (every live one: a view the index did not shortlist
  // joins with no correspondences of its own), then the views whose features found the largest
  // share of index correspondences (a share, as the confidence is: a large view collects more
  // chance matches than a small one, and the index's ratio test, blind to the frame features
  // outside a leaf, lets many through); ties by (object, view) so that the cut does not depend on
  // the order of the leaves.
  std::vector<char> is_first(shortlist.size(), 0);
  if (options_.rematch_followed && !first.empty()) {
    std::vector<int64_t> ids(first);
    std::sort(ids.begin(), ids.end());
    auto named = [&](int64_t id) { return std::binary_search(ids.begin(), ids.end(), id); };
    std::vector<const Slot*> listed;
    for (size_t i = 0; i < shortlist.size(); ++i) {
      if (named(shortlist[i].object_id)) {
        is_first[i] = 1;
        listed.push_back(slots[i]);
      }
    }
    std::sort(listed.begin(), listed.end());
    for (const auto& s : slots_) {
      if (!s->alive || !named(s->object_id) ||
          std::binary_search(listed.begin(), listed.end(), s.get())) {
        continue;
      }
      shortlist.push_back({s->object_id, s->view_id, {}});
      slots.push_back(s.get());
      is_first.push_back(1);
    }
  }
  std::vector<size_t> order(shortlist.size());
  std::vector<double> score(shortlist.size());
  for (size_t i = 0; i < shortlist.size(); ++i) {
    score[i] = static_cast<double>(shortlist[i].correspondences.size()) /
               std::max(1, slots[i]->descriptors.rows);
  }
  std::iota(order.begin(), order.end(), size_t{0});
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    if (is_first[a] != is_first[b]) return is_first[a] > is_first[b];
    if (score[a] != score[b]) return score[a] > score[b];
    const ViewMatches& x = shortlist[a];
    const ViewMatches& y = shortlist[b];
    return x.object_id != y.object_id ? x.object_id < y.object_id : x.view_id < y.view_id;
  });
  // In rank order, while the exact work fits the budget (a view that does not fit is skipped and
  // the next, smaller one may still fit); the first-ranked view always gets the rule, however
  // large (a view of 5,000 features against a frame of 6,500 is three budgets on its own, and it
  // is the one most likely to be in the frame).
  const int64_t frame_rows = frame_u8.rows;
  int64_t spent = 0;
  std::vector<size_t> exact_list;
  std::vector<ViewMatches> out;
  int past_budget = 0;
  for (size_t i : order) {
    const int64_t cost = static_cast<int64_t>(slots[i]->descriptors.rows) * frame_rows;
    if (spent + cost <= options_.rematch_budget_pairs ||
        (exact_list.empty() && options_.rematch_budget_pairs > 0)) {
      spent += cost;
      exact_list.push_back(i);
    } else if (static_cast<int>(shortlist[i].correspondences.size()) >= min_matches) {
      shortlist[i].exact = false;
      shortlist[i].rank = past_budget++;
      out.push_back(std::move(shortlist[i]));  // past the budget: the index's correspondences
    }
  }
  stats->shortlisted = static_cast<int>(shortlist.size());
  stats->rematched = static_cast<int>(exact_list.size());
  if (exact_list.empty()) return out;
  const ExactFrame frame(frame_u8);
  std::vector<ViewMatches> exact(exact_list.size());
  cv::parallel_for_(cv::Range(0, static_cast<int>(exact_list.size())), [&](const cv::Range& r) {
    for (int k = r.start; k < r.end; ++k) {
      const Slot& slot = *slots[exact_list[k]];
      exact[k].object_id = slot.object_id;
      exact[k].view_id = slot.view_id;
      exact[k].correspondences = MatchExhaustiveU8(slot.descriptors, frame, options);
    }
  });
  for (ViewMatches& vm : exact) {
    if (static_cast<int>(vm.correspondences.size()) >= min_matches) out.push_back(std::move(vm));
  }
  return out;
}

}  // namespace reacq
