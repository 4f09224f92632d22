// The stages of Detect, each on its own (core/engine/*.h): verification and its named checks,
// global matching, multiple-view reasoning, the object registry, the track manager and the
// growth policy, on a seeded synthetic scene.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <random>
#include <vector>

#include "core/engine/growth_policy.h"
#include "core/engine/matching_stages.h"
#include "core/engine/object_registry.h"
#include "core/engine/options.h"
#include "core/engine/track_manager.h"
#include "core/engine/verification.h"
#include "core/features/features.h"
#include "core/matching/matcher.h"
#include "core/store/object_store.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::testing::HasSubstr;

constexpr int kTexW = testing::kObjectTextureWidth, kTexH = testing::kObjectTextureHeight;
constexpr int64_t kFrameNs = 33'333'333;  // 30 fps

const cv::Mat& Texture() { return testing::ObjectTexture(1); }
const Polygon& Gesture() { return testing::ObjectGesture(); }

// The object at `scale` of the texture, shifted by `dx` px from the frame's centre.
testing::Scene SceneAt(double scale, double dx) {
  testing::SceneOptions o;
  o.frame_from_texture =
      testing::SimilarityAbout(scale, 0.0, {kTexW / 2.0, kTexH / 2.0}, {320.0 + dx, 240.0});
  o.photometric.noise_sigma = 2.0;
  return testing::MakeScene(Texture(), Gesture(), o);
}

// The teach view of the object, cut from the scene at 0.4 as Teach would cut it.
View TeachView(const EngineOptions& options) {
  const testing::Scene s = SceneAt(0.4, 0.0);
  const FeatureSet features = ExtractFeatures(s.image, options.features).value();
  const FeatureSet selected =
      SelectFeatures(features, KeypointsInPolygon(features, s.true_polygon));
  View v;
  v.id = 1;
  v.from_user = true;
  v.gesture = s.true_polygon;
  v.teach_gesture_undistorted = s.true_polygon;
  v.image_width = s.image.cols;
  v.image_height = s.image.rows;
  v.points = selected.points;
  v.points_undistorted = selected.points;
  v.descriptors = selected.descriptors;
  v.camera_id = "front";
  return v;
}

Object TaughtObject(const EngineOptions& options, int64_t id = 7) {
  Object o;
  o.id = id;
  o.name = "poster";
  o.views.push_back(TeachView(options));
  o.next_view_id = 2;
  return o;
}

// A frame's features and the exhaustive correspondences of `view` with them.
struct MatchedFrame {
  testing::Scene scene;
  FeatureSet features;
  std::vector<cv::Point2d> undistorted;
  std::vector<Correspondence> correspondences;
};
MatchedFrame MatchFrame(const View& view, double scale, double dx, const EngineOptions& options) {
  MatchedFrame m;
  m.scene = SceneAt(scale, dx);
  m.features = ExtractFeatures(m.scene.image, options.features).value();
  m.undistorted = m.features.points;
  m.correspondences =
      MatchExhaustive(NormalizeDescriptors(view.descriptors),
                      NormalizeDescriptors(m.features.descriptors), options.matching);
  return m;
}

TEST(VerifierTest, VerifiesTheObjectWhereItIs) {
  const EngineOptions options = EngineOptions::Defaults();
  const Object o = TaughtObject(options);
  const MatchedFrame m = MatchFrame(o.views[0], 0.4, 40.0, options);
  const Verifier verify(m.features, m.undistorted, CameraCalibration{}, options);
  const Verdict v = verify.Verify(o, 0, m.correspondences, false);
  ASSERT_TRUE(v.hypothesis) << v.check << ": " << v.reason;
  EXPECT_EQ(v.check, "");
  EXPECT_GT(HullIoU(v.hypothesis->polygon, m.scene.true_polygon), 0.9);
  EXPECT_EQ(v.hypothesis->object_id, 7);
  EXPECT_EQ(v.hypothesis->num_matches, static_cast<int>(m.correspondences.size()));
  EXPECT_FALSE(v.hypothesis->guided);
}

// Each check refuses in its turn, and says so by name.
TEST(VerifierTest, EachCheckRefusesByName) {
  const EngineOptions defaults = EngineOptions::Defaults();
  const Object o = TaughtObject(defaults);
  const MatchedFrame m = MatchFrame(o.views[0], 0.4, 40.0, defaults);
  const int n = static_cast<int>(m.correspondences.size());
  ASSERT_GT(n, 40);
  struct Case {
    const char* check;
    void (*set)(EngineOptions*, int n);
  };
  const Case cases[] = {
      {"view_can_reach_t_c", [](EngineOptions* e, int k) { e->min_correspondences = k + 1; }},
      {"view_can_reach_t_c", [](EngineOptions* e, int) { e->min_model_keypoints = 100000; }},
      {"min_inliers", [](EngineOptions* e, int k) { e->min_inliers = k + 1; }},
      {"distinct_inliers", [](EngineOptions* e, int k) { e->min_distinct_inliers = k + 1; }},
      {"degeneracy", [](EngineOptions* e, int) { e->reasoning.sanity.min_area_ratio = 2.0; }},
  };
  for (const Case& c : cases) {
    EngineOptions options = defaults;
    c.set(&options, n);
    const Verifier verify(m.features, m.undistorted, CameraCalibration{}, options);
    const Verdict v = verify.Verify(o, 0, m.correspondences, false);
    EXPECT_FALSE(v.hypothesis) << c.check;
    EXPECT_EQ(v.check, c.check);
    // Every name a refusal reports is one kVerificationChecks lists (what logs and docs name).
    EXPECT_THAT(
        std::vector<std::string>(std::begin(kVerificationChecks), std::end(kVerificationChecks)),
        ::testing::Contains(v.check));
    EXPECT_FALSE(v.reason.empty()) << c.check;
  }
  // Correspondences of the view's features with unrelated frame features: no estimate survives.
  std::vector<Correspondence> shuffled = m.correspondences;
  for (size_t i = 0; i < shuffled.size(); ++i) {
    shuffled[i].frame_index = static_cast<int>((i * 7919) % m.features.size());
  }
  const Verifier verify(m.features, m.undistorted, CameraCalibration{}, defaults);
  const Verdict v = verify.Verify(o, 0, shuffled, false);
  EXPECT_FALSE(v.hypothesis);
  EXPECT_THAT(std::string(v.check), ::testing::AnyOf("estimator", "min_inliers", "distinct_inliers",
                                                     "confidence", "degeneracy", "weak_evidence"));
}

ViewHypothesis Hyp(int64_t object, int view_index, int64_t view_id, double confidence, int inliers,
                   bool guided) {
  ViewHypothesis h;
  h.object_id = object;
  h.view_index = view_index;
  h.view_id = view_id;
  h.confidence = confidence;
  h.num_inliers = inliers;
  h.num_matches = inliers + 5;
  h.guided = guided;
  h.polygon = {{0, 0}, {10, 0}, {10, 10}, {0, 10}};
  return h;
}

TEST(MultipleViewTest, OneHypothesisPerViewTheGuidedOneOnlyWithMoreInliers) {
  ObjectRegistry registry(IndexOptions{});
  auto entry = std::make_unique<ObjectRegistry::Entry>();
  entry->object.id = 3;
  entry->object.name = "crate";
  entry->object.views.resize(2);
  entry->object.views[0].id = 1;
  entry->object.views[1].id = 5;
  registry.entries()[3] = std::move(entry);
  for (const int guided_inliers : {25, 40}) {
    std::vector<std::optional<ViewHypothesis>> global = {Hyp(3, 0, 1, 0.3, 30, false), std::nullopt,
                                                         Hyp(3, 1, 5, 0.2, 20, false)};
    std::vector<std::optional<ViewHypothesis>> guided = {Hyp(3, 0, 1, 0.35, guided_inliers, true)};
    std::vector<ViewHypothesis> hypotheses;
    std::map<int64_t, Detection> global_of_guided;
    const std::vector<Detection> d = ReasonOverViews(registry, std::move(global), std::move(guided),
                                                     ReasoningOptions{}, &hypotheses,
                                                     &global_of_guided);
    // The guided detection's view verified globally too: that is where a view would be cut.
    if (guided_inliers > 30) {
      ASSERT_EQ(global_of_guided.count(3), 1u);
      EXPECT_FALSE(global_of_guided.at(3).guided);
      EXPECT_EQ(global_of_guided.at(3).view_id, 1);
      EXPECT_EQ(global_of_guided.at(3).num_inliers, 30);
    } else {
      EXPECT_TRUE(global_of_guided.empty());
    }
    ASSERT_EQ(hypotheses.size(), 2u);  // one per view
    EXPECT_EQ(hypotheses[0].guided, guided_inliers > 30);
    ASSERT_EQ(d.size(), 1u);  // one per object
    EXPECT_EQ(d[0].name, "crate");
    EXPECT_EQ(d[0].view_id, guided_inliers > 30 ? 1 : 1);
    EXPECT_EQ(d[0].guided, guided_inliers > 30);
    EXPECT_EQ(d[0].num_inliers, guided_inliers > 30 ? guided_inliers : 30);
  }
}

TEST(GlobalMatchingTest, FindsTheTaughtViewThroughTheIndex) {
  const EngineOptions options = EngineOptions::Defaults();
  ObjectRegistry registry(options.index);
  auto entry = std::make_unique<ObjectRegistry::Entry>();
  entry->object = TaughtObject(options);
  registry.index().AddView(7, 1, entry->object.views[0].descriptors);
  registry.entries()[7] = std::move(entry);
  const MatchedFrame m = MatchFrame(registry.Find(7)->views[0], 0.4, -30.0, options);
  const Verifier verify(m.features, m.undistorted, CameraCalibration{}, options);
  const std::vector<std::optional<ViewHypothesis>> found =
      MatchGlobally(registry, m.features, {}, verify, options);
  ASSERT_EQ(found.size(), 1u);
  ASSERT_TRUE(found[0]);
  EXPECT_GT(HullIoU(found[0]->polygon, m.scene.true_polygon), 0.9);
  // An object no longer in the registry is not verified, though the index still has its view.
  registry.entries().clear();
  const auto gone = MatchGlobally(registry, m.features, {}, verify, options);
  for (const auto& h : gone) EXPECT_FALSE(h);
}

// Issue 33: past the rematch budget, an object's other views are verified only when a view of it
// was verified in the first pass (index_past_budget_by_object).
TEST(GlobalMatchingTest, PastTheBudgetAnObjectsOtherViewsWaitForItsFirst) {
  for (const bool by_object : {true, false}) {
    EngineOptions options = EngineOptions::Defaults();
    options.index.min_descriptors = 0;        // a trained tree, however small the database
    options.index.rematch_budget_pairs = 1;   // only the first-ranked view gets the exact rule
    options.index.past_budget_by_object = by_object;
    ObjectRegistry registry(options.index);
    const Object taught = TaughtObject(options);
    // Object 7: the taught view twice. Object 9: the same descriptors three times at the wrong
    // places (the points shuffled), so no homography verifies it.
    auto add = [&](int64_t id, int views, bool scrambled) {
      auto entry = std::make_unique<ObjectRegistry::Entry>();
      entry->object = taught;
      entry->object.id = id;
      entry->object.views.clear();
      for (int v = 1; v <= views; ++v) {
        View view = taught.views[0];
        view.id = v;
        if (scrambled) {
          std::mt19937 shuffle_a(v), shuffle_b(v);
          std::shuffle(view.points.begin(), view.points.end(), shuffle_a);
          std::shuffle(view.points_undistorted.begin(), view.points_undistorted.end(), shuffle_b);
        }
        registry.index().AddView(id, v, view.descriptors);
        entry->object.views.push_back(std::move(view));
      }
      registry.entries()[id] = std::move(entry);
    };
    add(7, 2, false);
    add(9, 3, true);
    const MatchedFrame m = MatchFrame(taught.views[0], 0.4, -30.0, options);
    const Verifier verify(m.features, m.undistorted, CameraCalibration{}, options);
    GlobalMatchStats stats;
    const std::vector<std::optional<ViewHypothesis>> found =
        MatchGlobally(registry, m.features, {}, verify, options, &stats);
    int verified7 = 0, verified9 = 0;
    for (const auto& h : found) {
      if (h && h->object_id == 7) ++verified7;
      if (h && h->object_id == 9) ++verified9;
    }
    EXPECT_EQ(verified7, 2) << "by_object " << by_object;  // both views of the found object
    EXPECT_EQ(verified9, 0) << "by_object " << by_object;
    ASSERT_EQ(found.size(), 5u);
    EXPECT_EQ(stats.candidates, by_object ? 3 : 5);  // 9's other two views wait, and are dropped
  }
}

TEST(ObjectRegistryTest, TheFrameGapCountsTheCameraThatGaveTheLastView) {
  ObjectRegistry registry(IndexOptions{});
  auto entry = std::make_unique<ObjectRegistry::Entry>();
  ObjectRegistry::Entry* e = entry.get();
  registry.entries()[1] = std::move(entry);
  registry.CountFrame("front");
  const int64_t t0 = 1'000'000'000;
  registry.MarkViewAdded(e, "front", t0);
  for (int i = 0; i < 3; ++i) registry.CountFrame("front");
  for (int i = 0; i < 5; ++i) registry.CountFrame("back");
  // Three frames of a 30 fps camera, 0.1 s later: 3.
  EXPECT_EQ(registry.FramesSinceLastView(*e, "front", t0 + 100'000'000), 3);
  EXPECT_EQ(registry.FramesSinceLastView(*e, "back", t0 + 100'000'000), 8);  // every frame counts
  // The same three frames of a 2 Hz camera, 1.5 s later: 45 frames of 30 fps video.
  EXPECT_EQ(registry.FramesSinceLastView(*e, "front", t0 + 1'500'000'000), 45);
  // A clock that went back counts frames only.
  EXPECT_EQ(registry.FramesSinceLastView(*e, "front", t0 - 5'000'000'000), 3);
}

TEST(ObjectRegistryTest, AViewIsAddedOnlyAfterTheStoreTookItAndReplacesInOneStep) {
  const EngineOptions options = EngineOptions::Defaults();
  MemoryObjectStore store;
  ObjectRegistry registry(options.index);
  auto entry = std::make_unique<ObjectRegistry::Entry>();
  entry->object = TaughtObject(options);
  ASSERT_TRUE(store.InsertObject(entry->object).ok());
  ObjectRegistry::Entry* e = entry.get();
  registry.entries()[7] = std::move(entry);
  View second = e->object.views[0];
  second.id = 2;
  second.from_user = false;
  int64_t replaced = -1;
  ASSERT_TRUE(registry.AddView(&store, e, second, -1, &replaced));
  EXPECT_EQ(replaced, 0);
  EXPECT_EQ(e->object.views.size(), 2u);
  EXPECT_EQ(e->object.next_view_id, 3);
  View third = second;
  third.id = 3;
  ASSERT_TRUE(registry.AddView(&store, e, third, 1, &replaced));
  EXPECT_EQ(replaced, 2);
  ASSERT_EQ(e->object.views.size(), 2u);
  EXPECT_EQ(e->object.views[1].id, 3);
  EXPECT_EQ(store.LoadAll().value()[0].views.size(), 2u);
  // A view the store refuses (its object is not there) is not added to memory.
  ObjectRegistry other(options.index);
  auto stranger = std::make_unique<ObjectRegistry::Entry>();
  stranger->object = TaughtObject(options, 99);
  ObjectRegistry::Entry* s = stranger.get();
  other.entries()[99] = std::move(stranger);
  EXPECT_FALSE(other.AddView(&store, s, third, -1, &replaced));
  EXPECT_EQ(s->object.views.size(), 1u);
}

TEST(ObjectRegistryTest, ASightingOfAViewNoLongerThereIsNotRecorded) {
  ObjectRegistry registry(IndexOptions{});
  auto entry = std::make_unique<ObjectRegistry::Entry>();
  entry->object.id = 4;
  entry->object.views.resize(1);
  entry->object.views[0].id = 1;
  ObjectRegistry::Entry* e = entry.get();
  registry.entries()[4] = std::move(entry);
  Frame frame;
  frame.timestamp_ns = 123;
  frame.camera_id = "front";
  Detection d;
  d.object_id = 4;
  d.view_id = 9;  // replaced since
  d.view_index = 0;
  d.polygon = {{0, 0}, {10, 0}, {10, 10}};
  std::vector<LastSeenUpdate> updates;
  EXPECT_FALSE(registry.RecordSighting(e, d, frame, CameraCalibration{}, &updates));
  EXPECT_TRUE(updates.empty());
  EXPECT_FALSE(e->object.last_seen);
  d.view_id = 1;
  EXPECT_TRUE(registry.RecordSighting(e, d, frame, CameraCalibration{}, &updates));
  ASSERT_EQ(updates.size(), 1u);
  ASSERT_TRUE(e->object.last_seen);
  EXPECT_EQ(e->object.last_seen->timestamp_ns, 123);
}

Frame FrameOf(const testing::Scene& s, int index) {
  Frame f;
  f.image = s.image;
  f.timestamp_ns = index * kFrameNs;
  f.camera_id = "front";
  return f;
}

// A track manager on the defaults, with object 7 taught on frame 0 of camera "front".
class TaughtTrackManagerTest : public ::testing::Test {
 protected:
  TaughtTrackManagerTest() : manager_(options_), teach_(SceneAt(0.4, 0.0)) {
    manager_.SeedTeach(FrameOf(teach_, 0), CameraCalibration{}, 7, teach_.true_polygon, false);
  }
  const EngineOptions options_ = EngineOptions::Defaults();
  TrackManager manager_;
  const testing::Scene teach_;
};

TEST_F(TaughtTrackManagerTest, ATaughtTrackPredictsTheNextFrameAndEndsPastTheStepLimit) {
  TrackManager& manager = manager_;
  const testing::Scene next = SceneAt(0.4, 6.0);
  {
    TrackManager::Session s = manager.Open("front", next.image);
    ASSERT_NE(s.state, nullptr);
    const TrackPredictions p = manager.Predict(*s.state, FrameOf(next, 1), CameraCalibration{});
    ASSERT_EQ(p.by_object.count(7), 1u);
    EXPECT_TRUE(p.by_object.at(7).ok) << p.by_object.at(7).reason;
    EXPECT_GT(HullIoU(p.by_object.at(7).polygon, next.true_polygon), 0.9);
    EXPECT_THAT(manager.FollowedIds(*s.state, kFrameNs), ::testing::Contains(7));
  }
  // A frame two seconds later: past track_max_step_s (a cut), the track ends and nothing is
  // predicted.
  TrackManager::Session s = manager.Open("front", next.image);
  Frame late = FrameOf(next, 61);
  const TrackPredictions p = manager.Predict(*s.state, late, CameraCalibration{});
  EXPECT_TRUE(p.by_object.empty());
  EXPECT_TRUE(s.state->tracks.empty());
}

TEST_F(TaughtTrackManagerTest, UpdateReportsTheUnreacquiredTrackAndSeedsTheVerifiedOne) {
  TrackManager& manager = manager_;
  const testing::Scene& teach = teach_;
  const testing::Scene next = SceneAt(0.4, 6.0);
  TrackManager::Session s = manager.Open("front", next.image);
  TrackPredictions p = manager.Predict(*s.state, FrameOf(next, 1), CameraCalibration{});
  // Not reacquired: reported from its track, TRACKED, with no view.
  std::vector<Detection> tracked =
      manager.Update(*s.state, FrameOf(next, 1), CameraCalibration{}, {}, p, {});
  ASSERT_EQ(tracked.size(), 1u);
  EXPECT_EQ(tracked[0].source, DetectionSource::kTracked);
  EXPECT_EQ(tracked[0].view_index, -1);
  EXPECT_TRUE(s.state->pending.empty());
  EXPECT_EQ(TrackManager::States(*s.state, FrameOf(next, 1).timestamp_ns),
            (std::map<int64_t, TrackState>{{7, TrackState::kCoasting}}));
  // Reacquired on the next frame: no tracked result, the track ends and a seed is left.
  const testing::Scene third = SceneAt(0.4, 12.0);
  p = manager.Predict(*s.state, FrameOf(third, 2), CameraCalibration{});
  Detection verified;
  verified.object_id = 7;
  verified.confidence = 0.9;
  verified.num_inliers = 100;
  verified.polygon = third.true_polygon;
  tracked = manager.Update(*s.state, FrameOf(third, 2), CameraCalibration{}, {verified}, p,
                           {{7, teach.true_polygon}});
  EXPECT_TRUE(tracked.empty());
  EXPECT_EQ(s.state->tracks.count(7), 0u);
  ASSERT_EQ(s.state->pending.count(7), 1u);
  EXPECT_DOUBLE_EQ(s.state->pending.at(7).identity.confidence, 1.0);  // the teach's, kept
  EXPECT_EQ(TrackManager::States(*s.state, FrameOf(third, 2).timestamp_ns),
            (std::map<int64_t, TrackState>{{7, TrackState::kConfirmed}}));
  // Gone from the next frame: the seed's track fails its failure test, and is lost.
  const testing::Scene empty = SceneAt(0.4, 12.0);
  cv::Mat blank(empty.image.size(), empty.image.type(), cv::Scalar::all(128));
  Frame gone = FrameOf(empty, 3);
  gone.image = blank;
  p = manager.Predict(*s.state, gone, CameraCalibration{});
  manager.Update(*s.state, gone, CameraCalibration{}, {}, p, {{7, teach.true_polygon}});
  EXPECT_EQ(TrackManager::States(*s.state, gone.timestamp_ns),
            (std::map<int64_t, TrackState>{{7, TrackState::kLost}}));
  EXPECT_STREQ(TrackStateName(TrackState::kLost), "lost");
}

// Every track that ends says which check or rule ended it (TrackEnd), on the frame it ended.
TEST(TrackManagerTest, AnEndedTrackSaysWhichCheckEndedIt) {
  const EngineOptions options = EngineOptions::Defaults();
  const testing::Scene teach = SceneAt(0.4, 0.0);
  auto ended_by = [&](const std::vector<TrackEnd>& ended) {
    std::vector<std::string> checks;
    for (const TrackEnd& e : ended) {
      EXPECT_FALSE(e.reason.empty()) << e.check;
      if (e.object_id == 7) checks.push_back(e.check);
    }
    return checks;
  };
  {  // A frame a second later: the step limit.
    TrackManager manager(options);
    manager.SeedTeach(FrameOf(teach, 0), CameraCalibration{}, 7, teach.true_polygon, false);
    TrackManager::Session s = manager.Open("front", teach.image);
    manager.Predict(*s.state, FrameOf(teach, 31), CameraCalibration{});
    EXPECT_THAT(ended_by(s.state->ended), ::testing::ElementsAre("step_limit"));
  }
  {  // The object is gone from the next frame: its prediction fails a check of the failure test.
    TrackManager manager(options);
    manager.SeedTeach(FrameOf(teach, 0), CameraCalibration{}, 7, teach.true_polygon, false);
    testing::Scene empty = teach;
    empty.image = testing::MakeFlatImage(teach.image.cols, teach.image.rows, 90);
    TrackManager::Session s = manager.Open("front", empty.image);
    TrackPredictions p = manager.Predict(*s.state, FrameOf(empty, 1), CameraCalibration{});
    ASSERT_EQ(p.by_object.count(7), 1u);
    EXPECT_FALSE(p.by_object.at(7).ok);
    const std::string check = p.by_object.at(7).check;
    EXPECT_THAT(std::vector<std::string>(std::begin(kTrackChecks), std::end(kTrackChecks)),
                ::testing::Contains(check));
    manager.Update(*s.state, FrameOf(empty, 1), CameraCalibration{}, {}, p, {});
    EXPECT_THAT(ended_by(s.state->ended), ::testing::ElementsAre(check));
    EXPECT_TRUE(s.state->tracks.empty());
  }
  {  // Another object's verified detection where the track is.
    TrackManager manager(options);
    manager.SeedTeach(FrameOf(teach, 0), CameraCalibration{}, 7, teach.true_polygon, false);
    const testing::Scene next = SceneAt(0.4, 6.0);
    TrackManager::Session s = manager.Open("front", next.image);
    TrackPredictions p = manager.Predict(*s.state, FrameOf(next, 1), CameraCalibration{});
    ASSERT_TRUE(p.by_object.at(7).ok);
    Detection other;
    other.object_id = 9;
    other.confidence = 0.9;
    other.num_inliers = 100;
    other.polygon = next.true_polygon;
    manager.Update(*s.state, FrameOf(next, 1), CameraCalibration{}, {other}, p,
                   {{9, next.true_polygon}});
    EXPECT_THAT(ended_by(s.state->ended), ::testing::ElementsAre("other_object"));
  }
}

TEST(TrackManagerTest, AWeakFirstSightLeavesNoSeed) {
  const EngineOptions options = EngineOptions::Defaults();
  TrackManager manager(options);
  const testing::Scene scene = SceneAt(0.4, 0.0);
  TrackManager::Session s = manager.Open("front", scene.image);
  TrackPredictions p = manager.Predict(*s.state, FrameOf(scene, 1), CameraCalibration{});
  Detection weak;
  weak.object_id = 8;
  weak.confidence = options.track.min_seed_confidence / 2;
  weak.num_inliers = options.track.min_seed_inliers;
  weak.polygon = scene.true_polygon;
  manager.Update(*s.state, FrameOf(scene, 1), CameraCalibration{}, {weak}, p, {});
  EXPECT_TRUE(s.state->pending.empty());
}

// The growth policy on one detection, with the frame's hypotheses.
struct Growth {
  MatchedFrame m;
  ViewHypothesis h;
  Detection d;
};
Growth GrowthAt(const Object& o, double scale, const EngineOptions& options) {
  Growth g;
  g.m = MatchFrame(o.views[0], scale, 0.0, options);
  const Verifier verify(g.m.features, g.m.undistorted, CameraCalibration{}, options);
  std::optional<ViewHypothesis> h = verify(o, 0, g.m.correspondences, false);
  EXPECT_TRUE(h);
  if (!h) return g;
  g.h = *h;
  g.d.object_id = o.id;
  g.d.confidence = h->confidence;
  g.d.polygon = h->polygon;
  g.d.frame_from_view = h->frame_from_view;
  g.d.frame_from_teach = h->frame_from_view;
  g.d.view_id = h->view_id;
  g.d.view_index = h->view_index;
  g.d.num_inliers = h->num_inliers;
  return g;
}

TEST(GrowthPolicyTest, AScaleChangeGrowsAViewCutFromTheFrameTheFrameGapHoldsItBack) {
  const EngineOptions options = EngineOptions::Defaults();
  const Object o = TaughtObject(options);
  Growth g = GrowthAt(o, 0.6, options);  // 1.5x the teach scale
  ASSERT_GT(g.h.num_inliers, 0);
  Frame frame = FrameOf(g.m.scene, 10);
  const CameraCalibration camera;
  const std::vector<ViewHypothesis> hypotheses = {g.h};
  const std::map<int64_t, TrackPrediction> predictions;
  const GrowthContext ctx{&frame, &camera, &g.m.features, &hypotheses, &predictions, nullptr};
  const std::optional<ProposedView> v =
      ProposeView(o, g.d, options.augmentation.min_frame_gap, ctx, options);
  ASSERT_TRUE(v);
  EXPECT_EQ(v->view.id, o.next_view_id);
  EXPECT_FALSE(v->view.from_user);
  EXPECT_EQ(v->replace_view_index, -1);
  EXPECT_NEAR(v->view.scale_to_teach, 1.5, 0.05);
  EXPECT_GT(HullIoU(v->view.gesture, g.m.scene.true_polygon), 0.9);
  EXPECT_GE(v->view.num_keypoints(), options.min_model_keypoints);
  // One frame too soon after the last view: no view.
  EXPECT_FALSE(ProposeView(o, g.d, options.augmentation.min_frame_gap - 1, ctx, options));
  // No scale change: no view (h_min).
  Growth same = GrowthAt(o, 0.4, options);
  const std::vector<ViewHypothesis> same_h = {same.h};
  const GrowthContext same_ctx{&frame, &camera, &same.m.features, &same_h, &predictions, nullptr};
  EXPECT_FALSE(ProposeView(o, same.d, 1000, same_ctx, options));
}

TEST(GrowthPolicyTest, AGuidedVerificationWithoutATrackGrowsNothing) {
  const EngineOptions options = EngineOptions::Defaults();
  const Object o = TaughtObject(options);
  Growth g = GrowthAt(o, 0.6, options);
  g.h.guided = true;
  g.d.guided = true;
  Frame frame = FrameOf(g.m.scene, 10);
  const CameraCalibration camera;
  const std::vector<ViewHypothesis> hypotheses = {g.h};
  const std::map<int64_t, TrackPrediction> predictions;  // no track agrees with it
  const GrowthContext ctx{&frame, &camera, &g.m.features, &hypotheses, &predictions, nullptr};
  EXPECT_FALSE(ProposeView(o, g.d, 1000, ctx, options));
}

TEST(GrowthPolicyTest, StaticKeyframesAreSpacedAndBounded) {
  EngineOptions options = EngineOptions::Defaults();
  options.augmentation.new_view_static_keyframes = 2;
  CameraTracks ct;
  Detection d;
  d.object_id = 1;
  d.polygon = {{0, 0}, {10, 0}, {10, 10}};
  Frame frame;
  for (int i = 0; i < 10; ++i) {
    frame.timestamp_ns = static_cast<int64_t>(i * 0.5e9);  // 0.5 s apart, spacing 1 s
    RecordStaticKeyframe(&ct, frame, {d}, FeatureSet{}, options);
  }
  ASSERT_EQ(ct.keyframes.size(), 2u);
  EXPECT_EQ(ct.keyframes.back().ns, static_cast<int64_t>(4e9));
  EXPECT_EQ(ct.keyframes.front().ns, static_cast<int64_t>(3e9));
  // A frame with nothing verified is no keyframe; none are kept without tracking state.
  frame.timestamp_ns = static_cast<int64_t>(10e9);
  RecordStaticKeyframe(&ct, frame, {}, FeatureSet{}, options);
  EXPECT_EQ(ct.keyframes.back().ns, static_cast<int64_t>(4e9));
  RecordStaticKeyframe(nullptr, frame, {d}, FeatureSet{}, options);  // no crash, nothing kept
}

}  // namespace
}  // namespace reacq
