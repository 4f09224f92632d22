#include "core/matching/index.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <queue>
#include <sstream>

#include <Eigen/Core>

#include "core/features/features.h"

namespace reacq {

Status IndexOptions::Check() const {
  if (branching < 2 || branching > 256) {
    return InvalidArgument("index.branching = " + std::to_string(branching) + " must be in [2, 256]");
  }
  if (depth < 1 || depth > 6) {
    return InvalidArgument("index.depth = " + std::to_string(depth) + " must be in [1, 6]");
  }
  if (leaves_checked < 1) {
    return InvalidArgument("index.leaves_checked = " + std::to_string(leaves_checked) +
                           " must be >= 1");
  }
  if (min_descriptors < 0 || training_sample < branching || kmeans_iterations < 1) {
    return InvalidArgument("index: min_descriptors >= 0, training_sample >= branching and "
                           "kmeans_iterations >= 1 are required");
  }
  return Status::Ok();
}

struct DescriptorIndex::Slot {
  int64_t object_id = 0;
  int64_t view_id = 0;
  bool alive = false;
  cv::Mat descriptors;           // shared with the view
  std::vector<float> inv_norm;   // 1 / L2 norm per row (0 for a zero row)
  std::vector<int> leaf;         // per row, when trained
  uint32_t base = 0;             // global id of row 0
};

// Per-call bookkeeping of the best and second-best frame feature of each touched view feature.
struct DescriptorIndex::Scratch {
  std::vector<uint32_t> stamp;
  std::vector<float> best;
  std::vector<float> second;
  std::vector<int> best_frame;
  std::vector<uint32_t> touched;
  uint32_t current = 0;
  void Reserve(size_t n) {
    if (stamp.size() < n) {
      stamp.resize(n, 0);
      best.resize(n);
      second.resize(n);
      best_frame.resize(n);
    }
  }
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

inline int DotU8(const uint8_t* a, const uint8_t* b) {
  int s = 0;
  for (int k = 0; k < kDescriptorSize; ++k) s += static_cast<int>(a[k]) * static_cast<int>(b[k]);
  return s;
}

std::vector<float> InverseNorms(const cv::Mat& d) {
  std::vector<float> out(d.rows);
  for (int r = 0; r < d.rows; ++r) {
    const uint8_t* p = d.ptr<uint8_t>(r);
    const int n2 = DotU8(p, p);
    out[r] = n2 > 0 ? static_cast<float>(1.0 / std::sqrt(static_cast<double>(n2))) : 0.f;
  }
  return out;
}

}  // namespace

DescriptorIndex::DescriptorIndex(const IndexOptions& options) : options_(options) {}
DescriptorIndex::~DescriptorIndex() = default;

size_t DescriptorIndex::MemoryBytes() const {
  size_t bytes = centres_.total() * centres_.elemSize();
  for (const auto& s : slots_) {
    bytes += sizeof(Slot) + s->inv_norm.capacity() * sizeof(float) + s->leaf.capacity() * sizeof(int);
  }
  for (const auto& l : leaves_) bytes += l.capacity() * sizeof(l[0]) + sizeof(l);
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
  slot->inv_norm = InverseNorms(descriptors_u8);
  slot->base = next_base_;
  next_base_ += static_cast<uint32_t>(descriptors_u8.rows);
  num_descriptors_ += descriptors_u8.rows;
  Slot* raw = slot.get();
  slots_.push_back(std::move(slot));
  if (trained()) AssignSlot(raw);
  MaybeRetrain();
}

void DescriptorIndex::RemoveView(int64_t object_id, int64_t view_id) {
  for (auto& s : slots_) {
    if (s->alive && s->object_id == object_id && s->view_id == view_id) {
      s->alive = false;
      num_descriptors_ -= s->descriptors.rows;
      const uint32_t slot_index = static_cast<uint32_t>(&s - &slots_[0]);
      for (int leaf : std::vector<int>(s->leaf.begin(), s->leaf.end())) {
        auto& list = leaves_[leaf];
        list.erase(std::remove_if(list.begin(), list.end(),
                                  [&](const auto& e) { return e.first == slot_index; }),
                   list.end());
      }
      s->descriptors = cv::Mat();
      s->inv_norm.clear();
      s->leaf.clear();
      ++free_slots_;
    }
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
  if (options_.exhaustive) return;
  if (num_descriptors_ < static_cast<size_t>(options_.min_descriptors)) return;
  // Retrain when the database has doubled since the last training, so that the tree keeps
  // fitting it; the cost (about a second at a million descriptors) is amortised.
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
        for (int k = 0; k < kDescriptorSize; ++k) {
          sample(static_cast<Eigen::Index>(row), k) = p[k] * s->inv_norm[r];
        }
        ++row;
        next += step;
      }
    }
    sample.conservativeResize(static_cast<Eigen::Index>(row), kDescriptorSize);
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
    if (task.level >= options_.depth || static_cast<int>(task.rows.size()) < 2 * k) continue;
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
  leaves_.assign(static_cast<size_t>(leaves), {});
  for (auto& s : slots_) AssignSlot(s.get());
  trained_at_ = num_descriptors_;
}

int DescriptorIndex::NearestLeaf(const float* q) const {
  int node = 0;
  while (first_child_[node] >= 0) {
    int best = first_child_[node];
    float best_dot = -2.f;
    for (int c = first_child_[node]; c < first_child_[node] + num_children_[node]; ++c) {
      const float* p = centres_.ptr<float>(c);
      float d = 0.f;
      for (int k = 0; k < kDescriptorSize; ++k) d += p[k] * q[k];
      if (d > best_dot) {
        best_dot = d;
        best = c;
      }
    }
    node = best;
  }
  return leaf_of_node_[node];
}

void DescriptorIndex::NearestLeaves(const float* q, int count, std::vector<int>* leaves) const {
  leaves->clear();
  // Best-bin-first: branches not taken wait in a queue ordered by their centre's similarity.
  std::priority_queue<std::pair<float, int>> pending;
  pending.push({2.f, 0});
  while (!pending.empty() && static_cast<int>(leaves->size()) < count) {
    int node = pending.top().second;
    pending.pop();
    while (first_child_[node] >= 0) {
      int best = -1;
      float best_dot = -2.f;
      for (int c = first_child_[node]; c < first_child_[node] + num_children_[node]; ++c) {
        const float* p = centres_.ptr<float>(c);
        float d = 0.f;
        for (int k = 0; k < kDescriptorSize; ++k) d += p[k] * q[k];
        if (d > best_dot) {
          if (best >= 0) pending.push({best_dot, best});
          best_dot = d;
          best = c;
        } else {
          pending.push({d, c});
        }
      }
      node = best;
    }
    leaves->push_back(leaf_of_node_[node]);
  }
}

void DescriptorIndex::AssignSlot(Slot* slot) {
  const uint32_t slot_index = static_cast<uint32_t>(
      std::find_if(slots_.begin(), slots_.end(), [&](const auto& s) { return s.get() == slot; }) -
      slots_.begin());
  slot->leaf.resize(slot->descriptors.rows);
  std::vector<float> q(kDescriptorSize);
  for (int r = 0; r < slot->descriptors.rows; ++r) {
    const uint8_t* p = slot->descriptors.ptr<uint8_t>(r);
    for (int k = 0; k < kDescriptorSize; ++k) q[k] = p[k] * slot->inv_norm[r];
    const int leaf = NearestLeaf(q.data());
    slot->leaf[r] = leaf;
    leaves_[leaf].emplace_back(slot_index, static_cast<uint32_t>(r));
  }
}

std::vector<ViewMatches> DescriptorIndex::MatchExhaustiveAll(const cv::Mat& frame_u8,
                                                             const MatchOptions& options,
                                                             int min_matches) const {
  std::vector<ViewMatches> out;
  const cv::Mat frame_normalized = NormalizeDescriptors(frame_u8);
  for (const auto& s : slots_) {
    if (!s->alive) continue;
    ViewMatches vm{s->object_id, s->view_id,
                   MatchExhaustive(NormalizeDescriptors(s->descriptors), frame_normalized, options)};
    if (static_cast<int>(vm.correspondences.size()) >= min_matches) out.push_back(std::move(vm));
  }
  return out;
}

std::vector<ViewMatches> DescriptorIndex::Match(const cv::Mat& frame_u8,
                                                const MatchOptions& options,
                                                int min_matches) const {
  std::vector<ViewMatches> out;
  if (frame_u8.rows == 0) return out;
  if (options_.exhaustive || !trained()) {
    out = MatchExhaustiveAll(frame_u8, options, min_matches);
  } else {
    std::unique_ptr<Scratch> scratch;
    {
      std::lock_guard<std::mutex> lock(scratch_mutex_);
      if (!scratch_pool_.empty()) {
        scratch = std::move(scratch_pool_.back());
        scratch_pool_.pop_back();
      }
    }
    if (!scratch) scratch = std::make_unique<Scratch>();
    Scratch& sc = *scratch;
    sc.Reserve(next_base_);
    if (++sc.current == 0) {  // stamp wrapped: clear
      std::fill(sc.stamp.begin(), sc.stamp.end(), 0);
      sc.current = 1;
    }
    sc.touched.clear();
    const std::vector<float> frame_inv = InverseNorms(frame_u8);
    std::vector<float> q(kDescriptorSize);
    std::vector<int> probe;
    for (int f = 0; f < frame_u8.rows; ++f) {
      const uint8_t* fp = frame_u8.ptr<uint8_t>(f);
      if (frame_inv[f] == 0.f) continue;
      for (int k = 0; k < kDescriptorSize; ++k) q[k] = fp[k] * frame_inv[f];
      NearestLeaves(q.data(), options_.leaves_checked, &probe);
      for (int leaf : probe) {
        for (const auto& [slot_index, row] : leaves_[leaf]) {
          const Slot& s = *slots_[slot_index];
          const float sim =
              static_cast<float>(DotU8(fp, s.descriptors.ptr<uint8_t>(static_cast<int>(row)))) *
              frame_inv[f] * s.inv_norm[row];
          const uint32_t g = s.base + row;
          if (sc.stamp[g] != sc.current) {
            sc.stamp[g] = sc.current;
            sc.best[g] = sim;
            sc.second[g] = -2.f;
            sc.best_frame[g] = f;
            sc.touched.push_back(g);
          } else if (sim > sc.best[g]) {
            sc.second[g] = sc.best[g];
            sc.best[g] = sim;
            sc.best_frame[g] = f;
          } else if (sim > sc.second[g]) {
            sc.second[g] = sim;
          }
        }
      }
    }
    // Collect per slot, applying the exhaustive rule's thresholds.
    const bool ratio_test = options.max_distance_ratio < 1.0;
    const double r2 = options.max_distance_ratio * options.max_distance_ratio;
    std::sort(sc.touched.begin(), sc.touched.end());
    std::map<uint32_t, std::vector<Correspondence>> per_slot;
    size_t slot_cursor = 0;
    for (uint32_t g : sc.touched) {
      const float s1 = sc.best[g];
      if (s1 < options.min_similarity) continue;
      if (ratio_test && sc.second[g] > -2.f) {
        const double d1 = std::max(0.0, 2.0 - 2.0 * s1);
        const double d2 = std::max(0.0, 2.0 - 2.0 * sc.second[g]);
        if (d1 > r2 * d2) continue;
      }
      while (slot_cursor + 1 < slots_.size() &&
             slots_[slot_cursor]->base + static_cast<uint32_t>(slots_[slot_cursor]->descriptors.rows) <= g) {
        ++slot_cursor;
      }
      const Slot& s = *slots_[slot_cursor];
      per_slot[static_cast<uint32_t>(slot_cursor)].push_back(
          {static_cast<int>(g - s.base), sc.best_frame[g], s1});
    }
    for (auto& [slot_index, corr] : per_slot) {
      if (static_cast<int>(corr.size()) < min_matches) continue;
      const Slot& s = *slots_[slot_index];
      out.push_back({s.object_id, s.view_id, std::move(corr)});
    }
    std::lock_guard<std::mutex> lock(scratch_mutex_);
    scratch_pool_.push_back(std::move(scratch));
  }
  std::sort(out.begin(), out.end(), [](const ViewMatches& a, const ViewMatches& b) {
    return a.object_id != b.object_id ? a.object_id < b.object_id : a.view_id < b.view_id;
  });
  return out;
}

}  // namespace reacq
