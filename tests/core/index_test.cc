// core/matching/index: the shared vocabulary-tree index must give the engine's matching rule
// (MatchExhaustive) on the views that matter, whatever the number of threads, and keep doing so
// as views are added, removed and the tree retrained.
#include "core/matching/index.h"

#include <gtest/gtest.h>

#include <iostream>
#include <limits>
#include <map>
#include <opencv2/core/utility.hpp>
#include <vector>

#include "core/features/features.h"
#include "core/geometry/homography.h"
#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

struct Database {
  std::vector<FeatureSet> views;  // view k is texture k + 1, taught fronto-parallel
  FeatureSet frame;               // texture 1 rotated and scaled over clutter
  Homography frame_from_view0;    // view 0 px -> frame px
};

// Built once: SIFT on a dozen synthetic frames is the slow part.
const Database& TestDatabase() {
  static const Database* db = [] {
    auto* d = new Database;
    const int kViews = 12;
    for (int k = 0; k < kViews; ++k) {
      const cv::Mat texture = testing::MakeTexture(600, 450, static_cast<uint64_t>(k + 1));
      const Polygon gesture = testing::DefaultGesture(600, 450);
      testing::TeachFrameOptions to;
      to.scale = 0.8;
      to.clutter_seed = 500 + k;
      const testing::TeachFrame tf = testing::MakeTeachFrame(texture, gesture, to);
      StatusOr<FeatureSet> f = ExtractFeatures(tf.image, {});
      CV_Assert(f.ok());
      d->views.push_back(SelectFeatures(*f, KeypointsInPolygon(*f, tf.gesture_teach)));
      if (k == 0) {
        testing::SceneOptions so;
        so.frame_from_texture = testing::SimilarityAbout(0.6, 30, {300, 225}, {330, 250});
        so.photometric.noise_sigma = 2.0;
        const testing::Scene scene = testing::MakeScene(texture, gesture, so);
        StatusOr<FeatureSet> fr = ExtractFeatures(scene.image, {});
        CV_Assert(fr.ok());
        d->frame = *fr;
        d->frame_from_view0 = scene.frame_from_texture * tf.teach_from_texture.inv();
      }
    }
    return d;
  }();
  return *db;
}

MatchOptions Rule() {
  MatchOptions m;
  m.min_similarity = 0.8;
  m.max_distance_ratio = 0.85;
  return m;
}

IndexOptions Trained() {
  IndexOptions o;
  o.min_descriptors = 0;  // use the tree whatever the size
  return o;
}

std::map<std::pair<int64_t, int64_t>, std::vector<Correspondence>> ByView(
    const std::vector<ViewMatches>& m) {
  std::map<std::pair<int64_t, int64_t>, std::vector<Correspondence>> out;
  for (const ViewMatches& v : m) out[{v.object_id, v.view_id}] = v.correspondences;
  return out;
}

size_t TotalDescriptors(const Database& db) {
  size_t n = 0;
  for (const FeatureSet& v : db.views) n += v.descriptors.rows;
  return n;
}

TEST(DescriptorIndexTest, FindsTheExhaustiveCorrespondencesOfTheTrueView) {
  const Database& db = TestDatabase();
  IndexOptions reference;
  reference.exhaustive = true;  // exactly MatchExhaustive, the rule the index approximates
  IndexOptions approximate = Trained();
  approximate.rematch = false;  // the index's own correspondences
  DescriptorIndex index(approximate), exhaustive(reference);
  for (size_t k = 0; k < db.views.size(); ++k) {
    index.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
    exhaustive.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  ASSERT_TRUE(index.trained());
  ASSERT_FALSE(exhaustive.trained());
  const std::vector<ViewMatches> fast = index.Match(db.frame.descriptors, Rule(), 4);
  const std::vector<ViewMatches> slow = exhaustive.Match(db.frame.descriptors, Rule(), 4);
  ASSERT_FALSE(fast.empty());
  ASSERT_FALSE(slow.empty());
  ASSERT_EQ(fast[0].object_id, 1);
  ASSERT_EQ(slow[0].object_id, 1);
  // Recall of the exhaustive rule's correspondences on the true view.
  std::map<int, int> fast_frame_of;
  for (const Correspondence& c : fast[0].correspondences) fast_frame_of[c.view_index] = c.frame_index;
  int found = 0;
  for (const Correspondence& c : slow[0].correspondences) {
    auto it = fast_frame_of.find(c.view_index);
    found += it != fast_frame_of.end() && it->second == c.frame_index;
  }
  const double recall = static_cast<double>(found) / slow[0].correspondences.size();
  std::cout << "[index] true view: exhaustive " << slow[0].correspondences.size() << ", index "
            << fast[0].correspondences.size() << ", recall " << recall << "\n";
  EXPECT_GT(slow[0].correspondences.size(), 80u);
  EXPECT_GE(recall, 0.8);
  // What the index adds is still geometrically right in the main.
  int good = 0;
  for (const Correspondence& c : fast[0].correspondences) {
    const cv::Point2d expected = Apply(db.frame_from_view0, db.views[0].points[c.view_index]);
    good += cv::norm(db.frame.points[c.frame_index] - expected) < 3.0;
  }
  EXPECT_GE(good, 0.85 * static_cast<double>(fast[0].correspondences.size()));
  // Correspondences are in view order, one per view feature, with in-range indices.
  for (const ViewMatches& vm : fast) {
    for (size_t i = 0; i < vm.correspondences.size(); ++i) {
      const Correspondence& c = vm.correspondences[i];
      ASSERT_GE(c.view_index, 0);
      ASSERT_LT(c.view_index, db.views[vm.object_id - 1].descriptors.rows);
      ASSERT_GE(c.frame_index, 0);
      ASSERT_LT(c.frame_index, db.frame.descriptors.rows);
      EXPECT_GE(c.similarity, 0.8f);
      if (i > 0) {
        ASSERT_LT(vm.correspondences[i - 1].view_index, c.view_index);
      }
    }
  }
}

TEST(DescriptorIndexTest, RematchedViewsGetExactlyTheRulesCorrespondences) {
  // The shortlist + exact rule (the default): every view the index keeps has exactly the
  // correspondences MatchExhaustive gives it, and the true view is kept.
  const Database& db = TestDatabase();
  IndexOptions reference;
  reference.exhaustive = true;
  IndexOptions unbounded = Trained();
  unbounded.rematch_budget_pairs = std::numeric_limits<int64_t>::max() / 2;  // every view fits
  DescriptorIndex index(unbounded), exhaustive(reference);
  for (size_t k = 0; k < db.views.size(); ++k) {
    index.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
    exhaustive.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  ASSERT_TRUE(index.trained());
  const auto fast = ByView(index.Match(db.frame.descriptors, Rule(), 4));
  const auto slow = ByView(exhaustive.Match(db.frame.descriptors, Rule(), 4));
  ASSERT_TRUE(fast.count({1, 1}));
  for (const auto& [key, corr] : fast) {
    ASSERT_TRUE(slow.count(key)) << "object " << key.first;
    const std::vector<Correspondence>& want = slow.at(key);
    ASSERT_EQ(corr.size(), want.size()) << "object " << key.first;
    for (size_t i = 0; i < corr.size(); ++i) {
      EXPECT_EQ(corr[i].view_index, want[i].view_index);
      EXPECT_EQ(corr[i].frame_index, want[i].frame_index);
      EXPECT_FLOAT_EQ(corr[i].similarity, want[i].similarity);
    }
  }
  // Without rematch the same view's correspondences are the index's own, and they differ (else
  // this test would not show anything).
  IndexOptions plain = Trained();
  plain.rematch = false;
  DescriptorIndex approximate(plain);
  for (size_t k = 0; k < db.views.size(); ++k) {
    approximate.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  const auto own = ByView(approximate.Match(db.frame.descriptors, Rule(), 4));
  ASSERT_TRUE(own.count({1, 1}));
  EXPECT_NE(own.at({1, 1}).size(), slow.at({1, 1}).size());
}

TEST(DescriptorIndexTest, PastTheRematchBudgetViewsKeepTheIndexCorrespondences) {
  const Database& db = TestDatabase();
  IndexOptions none = Trained();
  none.rematch_budget_pairs = 0;  // nothing fits: every view as without rematch
  IndexOptions plain = Trained();
  plain.rematch = false;
  DescriptorIndex a(none), b(plain);
  for (size_t k = 0; k < db.views.size(); ++k) {
    a.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
    b.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  const auto x = ByView(a.Match(db.frame.descriptors, Rule(), 4));
  const auto y = ByView(b.Match(db.frame.descriptors, Rule(), 4));
  ASSERT_EQ(x.size(), y.size());
  for (const auto& [key, corr] : y) {
    ASSERT_TRUE(x.count(key));
    EXPECT_EQ(x.at(key).size(), corr.size());
  }
  // A budget for exactly the true view's work: it alone is rematched (it ranks first).
  IndexOptions one = Trained();
  one.rematch_budget_pairs =
      static_cast<int64_t>(db.views[0].descriptors.rows) * db.frame.descriptors.rows;
  DescriptorIndex c(one);
  for (size_t k = 0; k < db.views.size(); ++k) {
    c.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  IndexOptions reference;
  reference.exhaustive = true;
  DescriptorIndex exhaustive(reference);
  exhaustive.AddView(1, 1, db.views[0].descriptors);
  const auto z = ByView(c.Match(db.frame.descriptors, Rule(), 4));
  const auto want = ByView(exhaustive.Match(db.frame.descriptors, Rule(), 4));
  ASSERT_TRUE(z.count({1, 1}));
  EXPECT_EQ(z.at({1, 1}).size(), want.at({1, 1}).size());
  // A budget smaller than any view: the first-ranked view still gets the rule, the rest keep the
  // index's correspondences (as with no budget at all).
  IndexOptions tiny = Trained();
  tiny.rematch_budget_pairs = 1;
  DescriptorIndex d(tiny);
  for (size_t k = 0; k < db.views.size(); ++k) {
    d.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  const auto w = ByView(d.Match(db.frame.descriptors, Rule(), 4));
  ASSERT_TRUE(w.count({1, 1}));
  EXPECT_EQ(w.at({1, 1}).size(), want.at({1, 1}).size());
  ASSERT_NE(x.at({1, 1}).size(), want.at({1, 1}).size());  // else this shows nothing
  for (const auto& [key, corr] : w) {
    if (key.first != 1) {
      EXPECT_EQ(corr.size(), y.at(key).size()) << "object " << key.first;
    }
  }
}

TEST(DescriptorIndexTest, ViewsOfObjectsNamedFirstAreRematchedFirst) {
  // Two objects with the same true view, and a budget for one view's exact work: the tie goes to
  // the lower id (object 1) unless the caller names object 50 first (the engine names the objects
  // followed on the frame's camera), and then object 50 gets the rule's correspondences and
  // object 1 keeps the index's own, which differ.
  const Database& db = TestDatabase();
  IndexOptions one = Trained();
  one.rematch_budget_pairs =
      static_cast<int64_t>(db.views[0].descriptors.rows) * db.frame.descriptors.rows;
  IndexOptions off = one;
  off.rematch_followed = false;
  DescriptorIndex index(one), ignoring(off);
  for (DescriptorIndex* x : {&index, &ignoring}) {
    x->AddView(1, 1, db.views[0].descriptors);
    x->AddView(50, 1, db.views[0].descriptors);
    for (size_t k = 1; k < db.views.size(); ++k) {
      x->AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
    }
    ASSERT_TRUE(x->trained());
  }
  IndexOptions reference;
  reference.exhaustive = true;
  DescriptorIndex exhaustive(reference);
  exhaustive.AddView(1, 1, db.views[0].descriptors);
  const size_t exact = ByView(exhaustive.Match(db.frame.descriptors, Rule(), 4)).at({1, 1}).size();

  const auto plain = ByView(index.Match(db.frame.descriptors, Rule(), 4));
  ASSERT_TRUE(plain.count({1, 1}) && plain.count({50, 1}));
  EXPECT_EQ(plain.at({1, 1}).size(), exact);
  const size_t approximate = plain.at({50, 1}).size();
  ASSERT_NE(approximate, exact);  // else the test shows nothing

  const auto named = ByView(index.Match(db.frame.descriptors, Rule(), 4, {50}));
  ASSERT_TRUE(named.count({1, 1}) && named.count({50, 1}));
  EXPECT_EQ(named.at({50, 1}).size(), exact);
  EXPECT_EQ(named.at({1, 1}).size(), approximate);
  // An unknown id named first changes nothing; with the option off the names are ignored.
  EXPECT_EQ(ByView(index.Match(db.frame.descriptors, Rule(), 4, {777})).at({1, 1}).size(), exact);
  const auto ignored = ByView(ignoring.Match(db.frame.descriptors, Rule(), 4, {50}));
  EXPECT_EQ(ignored.at({1, 1}).size(), exact);
  EXPECT_EQ(ignored.at({50, 1}).size(), approximate);
}

TEST(DescriptorIndexTest, SmallDatabasesAreSearchedExhaustively) {
  const Database& db = TestDatabase();
  IndexOptions o;
  o.min_descriptors = static_cast<int>(TotalDescriptors(db)) + 1;
  DescriptorIndex index(o);
  for (size_t k = 0; k < db.views.size(); ++k) {
    index.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  ASSERT_FALSE(index.trained());
  const std::vector<ViewMatches> got = index.Match(db.frame.descriptors, Rule(), 1);
  const cv::Mat frame_n = NormalizeDescriptors(db.frame.descriptors);
  std::map<int64_t, size_t> expected;
  for (size_t k = 0; k < db.views.size(); ++k) {
    const size_t n =
        MatchExhaustive(NormalizeDescriptors(db.views[k].descriptors), frame_n, Rule()).size();
    if (n > 0) expected[1 + static_cast<int64_t>(k)] = n;
  }
  std::map<int64_t, size_t> actual;
  for (const ViewMatches& v : got) actual[v.object_id] = v.correspondences.size();
  EXPECT_EQ(actual, expected);
}

TEST(DescriptorIndexTest, TheResultDoesNotDependOnTheNumberOfThreads) {
  const Database& db = TestDatabase();
  DescriptorIndex index(Trained());
  for (size_t k = 0; k < db.views.size(); ++k) {
    index.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  // OpenCV's default (every core) first: with TBB, raising the count after 1 is ignored.
  const int threads = cv::getNumThreads();
  const std::vector<ViewMatches> four = index.Match(db.frame.descriptors, Rule(), 1);
  cv::setNumThreads(1);
  const std::vector<ViewMatches> one = index.Match(db.frame.descriptors, Rule(), 1);
  cv::setNumThreads(threads);
  ASSERT_EQ(one.size(), four.size());
  for (size_t i = 0; i < one.size(); ++i) {
    ASSERT_EQ(one[i].object_id, four[i].object_id);
    ASSERT_EQ(one[i].correspondences.size(), four[i].correspondences.size());
    for (size_t j = 0; j < one[i].correspondences.size(); ++j) {
      EXPECT_EQ(one[i].correspondences[j].view_index, four[i].correspondences[j].view_index);
      EXPECT_EQ(one[i].correspondences[j].frame_index, four[i].correspondences[j].frame_index);
    }
  }
}

TEST(DescriptorIndexTest, RemovedViewsAreNotMatchedAndOthersAreUnchanged) {
  const Database& db = TestDatabase();
  DescriptorIndex index(Trained());
  for (size_t k = 0; k < db.views.size(); ++k) {
    index.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
    index.AddView(1 + static_cast<int64_t>(k), 2, db.views[k].descriptors);  // a second view
  }
  const size_t before_descriptors = index.num_descriptors();
  const auto before = ByView(index.Match(db.frame.descriptors, Rule(), 1));
  index.RemoveView(1, 1);
  EXPECT_EQ(index.num_views(), 2 * db.views.size() - 1);
  EXPECT_EQ(index.num_descriptors(), before_descriptors - db.views[0].descriptors.rows);
  std::vector<ViewMatches> after = index.Match(db.frame.descriptors, Rule(), 1);
  bool saw_object_1_view_2 = false;
  for (const ViewMatches& v : after) {
    EXPECT_FALSE(v.object_id == 1 && v.view_id == 1) << "removed view matched";
    saw_object_1_view_2 = saw_object_1_view_2 || (v.object_id == 1 && v.view_id == 2);
  }
  EXPECT_TRUE(saw_object_1_view_2);
  index.RemoveObject(1);
  after = index.Match(db.frame.descriptors, Rule(), 1);
  for (const ViewMatches& v : after) EXPECT_NE(v.object_id, 1);
  EXPECT_EQ(index.num_views(), 2 * (db.views.size() - 1));
  // Removing a view does not change what a view of the same leaves matches (here: an identical
  // copy of a removed view's descriptors stays matched as before).
  index.AddView(99, 1, db.views[0].descriptors);
  const auto readded = ByView(index.Match(db.frame.descriptors, Rule(), 1));
  const std::pair<int64_t, int64_t> copy{99, 1}, original{1, 1};
  ASSERT_TRUE(readded.count(copy));
  ASSERT_TRUE(before.count(original));
  EXPECT_EQ(readded.at(copy).size(), before.at(original).size());
}

// Issue 12: global feature ids were uint32, growing with every added view and compacted only on
// retraining; a full model under constant augmentation wraps them and correspondences then go
// to the wrong view. Simulated: the ids start 5000 below 2^32, then one object's view is
// replaced 40 times (about 30000 ids), with other objects' views indexed from before.
TEST(DescriptorIndexTest, IdsDoNotWrapUnderConstantViewReplacement) {
  const Database& db = TestDatabase();
  DescriptorIndex index(Trained());
  for (size_t k = 1; k < db.views.size(); ++k) {
    index.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  index.AddView(1, 1, db.views[0].descriptors);
  ASSERT_TRUE(index.trained());
  const auto reference = ByView(index.Match(db.frame.descriptors, Rule(), 1));
  ASSERT_TRUE(reference.count({1, 1}));
  const std::vector<Correspondence>& expected = reference.at({1, 1});
  index.SetNextIdForTesting(std::numeric_limits<uint32_t>::max() - 5000);
  const size_t views = index.num_views();
  for (int64_t v = 2; v <= 41; ++v) {
    index.AddView(1, v, db.views[0].descriptors);
    index.RemoveView(1, v - 1);
    ASSERT_EQ(index.num_views(), views);
    const auto now = ByView(index.Match(db.frame.descriptors, Rule(), 1));
    for (const auto& [key, c] : now) {
      if (key.first == 1) {
        EXPECT_EQ(key.second, v) << "a replaced view matched";
      }
    }
    ASSERT_TRUE(now.count({1, v})) << "view " << v << " lost its correspondences";
    const std::vector<Correspondence>& got = now.at({1, v});
    ASSERT_EQ(got.size(), expected.size()) << "view " << v;
    for (size_t i = 0; i < got.size(); ++i) {
      EXPECT_EQ(got[i].view_index, expected[i].view_index);
      EXPECT_EQ(got[i].frame_index, expected[i].frame_index);
    }
    // Other objects keep exactly their correspondences.
    for (const auto& [key, c] : reference) {
      if (key.first != 1) {
        EXPECT_EQ(now.count(key) ? now.at(key).size() : 0u, c.size());
      }
    }
  }
  // Dead slots do not pile up either.
  EXPECT_LE(index.num_slots(), 2 * views + 66);
}

TEST(DescriptorIndexTest, BulkLoadTrainsOnceAtTheEnd) {
  const Database& db = TestDatabase();
  IndexOptions o;
  o.min_descriptors = 1000;
  DescriptorIndex index(o);
  index.BeginBulkLoad();
  for (size_t k = 0; k < db.views.size(); ++k) {
    index.AddView(1 + static_cast<int64_t>(k), 1, db.views[k].descriptors);
  }
  ASSERT_GE(index.num_descriptors(), 1000u);
  EXPECT_FALSE(index.trained());  // still exhaustive while loading
  index.EndBulkLoad();
  EXPECT_TRUE(index.trained());
  const std::vector<ViewMatches> m = index.Match(db.frame.descriptors, Rule(), 8);
  ASSERT_FALSE(m.empty());
  EXPECT_EQ(m[0].object_id, 1);
  // Each indexed descriptor costs its 8-bit copy in a leaf plus 8 bytes, and a little for the tree.
  const double per = static_cast<double>(index.MemoryBytes()) / index.num_descriptors();
  EXPECT_GE(per, 136.0);
  EXPECT_LT(per, 400.0);
}

TEST(DescriptorIndexTest, EmptyFrameOrEmptyDatabaseMatchNothing) {
  const Database& db = TestDatabase();
  DescriptorIndex index(Trained());
  EXPECT_TRUE(index.Match(db.frame.descriptors, Rule(), 1).empty());
  index.AddView(1, 1, db.views[0].descriptors);
  EXPECT_TRUE(index.Match(cv::Mat(0, kDescriptorSize, CV_8U), Rule(), 1).empty());
  EXPECT_FALSE(index.Match(db.frame.descriptors, Rule(), 1).empty());
}

TEST(IndexOptionsTest, CheckNamesTheField) {
  IndexOptions o;
  o.branching = 1;
  EXPECT_THAT(o.Check(), testing::StatusIs(StatusCode::kInvalidArgument,
                                           ::testing::HasSubstr("index.branching")));
  o = IndexOptions();
  o.leaves_checked = 0;
  EXPECT_THAT(o.Check(), testing::StatusIs(StatusCode::kInvalidArgument,
                                           ::testing::HasSubstr("index.leaves_checked")));
  EXPECT_OK(IndexOptions().Check());
}

}  // namespace
}  // namespace reacq
