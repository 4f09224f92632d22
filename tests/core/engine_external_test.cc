// core/engine: changes another server made to a shared store, applied to this engine's memory
// and index only (ApplyExternal*): what is applied is detected, renamed, removed; applying twice
// changes nothing; nothing is written to the store.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/engine/reacquirer.h"
#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::reacq::testing::StatusIs;

constexpr int kTexW = 600;
constexpr int kTexH = 450;

const testing::TeachFrame& TeachScene() {
  static const testing::TeachFrame tf = [] {
    testing::TeachFrameOptions o;
    o.scale = 0.4;
    o.photometric.noise_sigma = 2.0;
    return testing::MakeTeachFrame(testing::MakeTexture(kTexW, kTexH, 1),
                                   testing::DefaultGesture(kTexW, kTexH), o);
  }();
  return tf;
}

Frame MakeFrame(const cv::Mat& image) {
  Frame f;
  f.image = image;
  return f;
}

std::unique_ptr<Reacquirer> NewEngine(ObjectStore* store = nullptr) {
  auto e = Reacquirer::Create(EngineOptions::Defaults(), store);
  EXPECT_OK(e);
  return e.ok() ? std::move(e).value() : nullptr;
}

// The object as server A holds it after Teach.
Object TaughtElsewhere(const std::string& name) {
  auto a = NewEngine();
  auto r = a->Teach(MakeFrame(TeachScene().image), TeachScene().gesture_teach, name);
  EXPECT_OK(r);
  auto o = a->GetObject(r->object_id);
  EXPECT_OK(o);
  return *o;
}

int Detections(Reacquirer* engine, const std::string& name) {
  auto r = engine->Detect(MakeFrame(TeachScene().image));
  EXPECT_OK(r);
  int n = 0;
  for (const Detection& d : r->detections) n += d.name == name ? 1 : 0;
  return n;
}

TEST(EngineExternalChanges, AnObjectTaughtElsewhereIsDetectedHereAndIdsMoveOn) {
  MemoryObjectStore store;
  auto b = NewEngine(&store);
  Object o = TaughtElsewhere("tire pallet");
  o.id = 7;  // as the shared store's sequence gave it
  b->ApplyExternalObject(o);
  b->ApplyExternalObject(o);  // twice: no-op
  EXPECT_EQ(b->num_objects(), 1);
  EXPECT_EQ(b->num_views(), 1);
  EXPECT_EQ(Detections(b.get(), "tire pallet"), 1);
  // Nothing was written through the store (the other server did that).
  auto stored = store.LoadAll();
  ASSERT_OK(stored);
  EXPECT_TRUE(stored->empty());
  // A Teach here proposes an id past what it holds.
  auto r = b->Teach(MakeFrame(TeachScene().image), TeachScene().gesture_teach, "crate");
  ASSERT_OK(r);
  EXPECT_GT(r->object_id, 7);
  // The name is taken here too, case-insensitively.
  EXPECT_THAT(
      b->Teach(MakeFrame(TeachScene().image), TeachScene().gesture_teach, "TIRE PALLET").status(),
      StatusIs(StatusCode::kAlreadyExists, ::testing::_));
}

TEST(EngineExternalChanges, ViewsAddedReplacedAndRemovedElsewhere) {
  auto b = NewEngine();
  Object o = TaughtElsewhere("box");
  b->ApplyExternalObject(o);
  View v = o.views[0];
  v.id = 5;
  v.from_user = false;
  EXPECT_OK(b->ApplyExternalView(o.id, v, 0));
  EXPECT_OK(b->ApplyExternalView(o.id, v, 0));  // twice: no-op
  auto held = b->GetObject(o.id);
  ASSERT_OK(held);
  ASSERT_EQ(held->views.size(), 2u);
  EXPECT_EQ(held->next_view_id, 6);  // a view Detect adds here takes a fresh id
  View w = v;
  w.id = 6;
  EXPECT_OK(b->ApplyExternalView(o.id, w, 5));  // 6 replaced 5
  held = b->GetObject(o.id);
  ASSERT_OK(held);
  ASSERT_EQ(held->views.size(), 2u);
  EXPECT_EQ(held->views[1].id, 6);
  EXPECT_OK(b->ApplyExternalRemoveView(o.id, 6));
  EXPECT_OK(b->ApplyExternalRemoveView(o.id, 1));  // the teach view is never removed
  EXPECT_EQ(b->num_views(), 1);
  EXPECT_EQ(Detections(b.get(), "box"), 1);
  EXPECT_THAT(b->ApplyExternalView(99, v, 0), StatusIs(StatusCode::kNotFound, ::testing::_));
}

TEST(EngineExternalChanges, RenameAndDeleteElsewhere) {
  auto b = NewEngine();
  Object o = TaughtElsewhere("box");
  b->ApplyExternalObject(o);
  EXPECT_OK(b->ApplyExternalRename(o.id, "Big Box"));
  auto q = b->QueryByName("big box");
  ASSERT_OK(q);
  EXPECT_EQ(q->id, o.id);
  EXPECT_EQ(Detections(b.get(), "Big Box"), 1);
  EXPECT_THAT(b->ApplyExternalRename(42, "x"), StatusIs(StatusCode::kNotFound, ::testing::_));
  b->ApplyExternalDelete(o.id);
  b->ApplyExternalDelete(o.id);  // twice, and unknown ids: no-op
  EXPECT_EQ(b->num_objects(), 0);
  EXPECT_EQ(Detections(b.get(), "Big Box"), 0);
}

}  // namespace
}  // namespace reacq
