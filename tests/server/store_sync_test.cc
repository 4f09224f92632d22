// server/store_sync: ReloadFromStore, what a fleet server does when the change log was pruned past
// its position: the engine ends up holding exactly the database's objects (added, replaced,
// removed), detects what it holds and nothing it dropped, and writes nothing to its store.
#include "server/store_sync.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

const testing::TeachFrame& TeachScene() {
  static const testing::TeachFrame tf = [] {
    testing::TeachFrameOptions o;
    o.scale = 0.4;
    o.photometric.noise_sigma = 2.0;
    return testing::MakeTeachFrame(testing::MakeTexture(600, 450, 1),
                                   testing::DefaultGesture(600, 450), o);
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

Object Taught(const std::string& name, int64_t id) {
  auto a = NewEngine();
  auto r = a->Teach(MakeFrame(TeachScene().image), TeachScene().gesture_teach, name);
  EXPECT_OK(r);
  auto o = a->GetObject(r->object_id);
  EXPECT_OK(o);
  o->id = id;
  return *o;
}

std::vector<std::string> Names(const Reacquirer& e) {
  std::vector<std::string> out;
  for (const ObjectSummary& s : e.ListObjects()) out.push_back(std::to_string(s.id) + ":" + s.name);
  return out;
}

TEST(ReloadFromStore, TheEngineHoldsExactlyTheDatabasesObjects) {
  MemoryObjectStore store;
  auto b = NewEngine(&store);
  const Object box = Taught("box", 3);
  b->ApplyExternalObject(box);
  b->ApplyExternalObject(Taught("crate", 5));  // deleted in the database meanwhile
  ASSERT_THAT(Names(*b), ::testing::ElementsAre("3:box", "5:crate"));
  Object renamed = box;
  renamed.name = "big box";
  server::ReloadFromStore(b.get(), {renamed, Taught("cup", 9)});
  EXPECT_THAT(Names(*b), ::testing::ElementsAre("3:big box", "9:cup"));
  // What it dropped is no longer detected; what it holds is, under its new name.
  auto r = b->Detect(MakeFrame(TeachScene().image));
  ASSERT_OK(r);
  std::vector<std::string> seen;
  for (const Detection& d : r->detections) seen.push_back(d.name);
  EXPECT_THAT(seen, ::testing::Not(::testing::Contains("crate")));
  EXPECT_THAT(seen, ::testing::Contains("big box"));
  // Nothing written through the store: the database already has it.
  auto stored = store.LoadAll();
  ASSERT_OK(stored);
  EXPECT_TRUE(stored->empty());
  // An empty database empties the engine.
  server::ReloadFromStore(b.get(), {});
  EXPECT_EQ(b->num_objects(), 0);
}

}  // namespace
}  // namespace reacq
