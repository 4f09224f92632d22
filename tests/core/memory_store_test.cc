#include <gtest/gtest.h>

#include "core/store/object_store.h"
#include "tests/testlib/status_matchers.h"

namespace reacq {
namespace {

Object SmallObject(int64_t id) {
  Object o;
  o.id = id;
  o.name = "crate " + std::to_string(id);
  View v;
  v.id = 1;
  v.camera_id = "cam";
  v.gesture = {{0, 0}, {10, 0}, {10, 10}, {0, 10}};
  o.views.push_back(v);
  o.next_view_id = 2;
  return o;
}

LastSeen SeenAt(int64_t t) {
  LastSeen s;
  s.timestamp_ns = t;
  s.camera_id = "cam";
  s.polygon = {{1, 1}, {5, 1}, {5, 5}};
  s.confidence = 0.5;
  s.view_id = 1;
  return s;
}

// Where an object was last seen is kept beside its serialised form; every path that reads or
// rewrites the object must see the newest one.
TEST(MemoryObjectStoreTest, LastSeenSurvivesEveryOtherChangeAndReachesLoadAll) {
  MemoryObjectStore store;
  ASSERT_OK(store.InsertObject(SmallObject(1)));
  ASSERT_OK(store.InsertObject(SmallObject(2)));
  ASSERT_OK(store.UpdateLastSeen(1, SeenAt(100), WorldEstimate{1, 2, 0, 0.5}));
  ASSERT_OK(store.UpdateLastSeen(1, SeenAt(200), std::nullopt));  // world kept from before

  StatusOr<std::vector<Object>> all = store.LoadAll();
  ASSERT_OK(all);
  ASSERT_EQ(all->size(), 2u);
  ASSERT_TRUE((*all)[0].last_seen.has_value());
  EXPECT_EQ((*all)[0].last_seen->timestamp_ns, 200);
  ASSERT_TRUE((*all)[0].world.has_value());
  EXPECT_EQ((*all)[0].world->x_m, 1);
  EXPECT_FALSE((*all)[1].last_seen.has_value());

  // A rewrite of the object (rename, new view) keeps it; a later update still wins.
  ASSERT_OK(store.RenameObject(1, "left crate"));
  View v2 = SmallObject(1).views[0];
  v2.id = 2;
  ASSERT_OK(store.InsertView(1, v2));
  all = store.LoadAll();
  ASSERT_OK(all);
  EXPECT_EQ((*all)[0].name, "left crate");
  EXPECT_EQ((*all)[0].views.size(), 2u);
  ASSERT_TRUE((*all)[0].last_seen.has_value());
  EXPECT_EQ((*all)[0].last_seen->timestamp_ns, 200);
  ASSERT_OK(store.UpdateLastSeen(1, SeenAt(300), WorldEstimate{7, 8, 0, 0}));
  all = store.LoadAll();
  ASSERT_OK(all);
  EXPECT_EQ((*all)[0].last_seen->timestamp_ns, 300);
  EXPECT_EQ((*all)[0].world->x_m, 7);

  // Unknown objects, alone or in a batch.
  EXPECT_EQ(store.UpdateLastSeen(9, SeenAt(1), std::nullopt).code(), StatusCode::kNotFound);
  std::vector<int64_t> not_found;
  ASSERT_OK(store.UpdateLastSeenBatch({{2, SeenAt(400), std::nullopt}, {9, SeenAt(400), std::nullopt}},
                                      &not_found));
  EXPECT_EQ(not_found, std::vector<int64_t>{9});
  ASSERT_OK(store.DeleteObject(1));
  EXPECT_EQ(store.UpdateLastSeen(1, SeenAt(500), std::nullopt).code(), StatusCode::kNotFound);
  all = store.LoadAll();
  ASSERT_OK(all);
  ASSERT_EQ(all->size(), 1u);
  EXPECT_EQ((*all)[0].last_seen->timestamp_ns, 400);
}

}  // namespace
}  // namespace reacq
