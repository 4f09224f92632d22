// WriteBehindStore (core/store/write_behind.h): Detect's writes queued and committed by a
// thread of their own, in order, bounded, with failed views taken back.
#include "core/store/write_behind.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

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

View ViewWithId(int64_t id) {
  View v = SmallObject(1).views[0];
  v.id = id;
  return v;
}

LastSeenUpdate SeenAt(int64_t object_id, int64_t t) {
  LastSeenUpdate u;
  u.object_id = object_id;
  u.last_seen.timestamp_ns = t;
  u.last_seen.camera_id = "cam";
  u.last_seen.polygon = {{1, 1}, {5, 1}, {5, 5}};
  u.last_seen.view_id = 1;
  return u;
}

// A memory store that logs each write with the thread that made it, and can hold its writes
// (until released) or refuse its views.
class RecordingStore : public MemoryObjectStore {
 public:
  Status InsertView(int64_t object_id, const View& view) override {
    Wait();
    Log("insert " + std::to_string(object_id) + "/" + std::to_string(view.id));
    if (fail_views) return Unavailable("the database is down");
    return MemoryObjectStore::InsertView(object_id, view);
  }
  Status ReplaceView(int64_t object_id, const View& view, int64_t replaced) override {
    Wait();
    Log("replace " + std::to_string(object_id) + "/" + std::to_string(view.id) + "<-" +
        std::to_string(replaced));
    if (fail_views) return Unavailable("the database is down");
    return MemoryObjectStore::ReplaceView(object_id, view, replaced);
  }
  Status DeleteObject(int64_t object_id) override {
    Log("delete " + std::to_string(object_id));
    return MemoryObjectStore::DeleteObject(object_id);
  }
  Status UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                             std::vector<int64_t>* not_found) override {
    std::string line = "seen";
    for (const LastSeenUpdate& u : updates) {
      line += " " + std::to_string(u.object_id) + "@" + std::to_string(u.last_seen.timestamp_ns);
    }
    Log(line);
    return MemoryObjectStore::UpdateLastSeenBatch(updates, not_found);
  }

  void Hold() {
    std::lock_guard<std::mutex> lock(m_);
    held_ = true;
  }
  void Release() {
    {
      std::lock_guard<std::mutex> lock(m_);
      held_ = false;
    }
    cv_.notify_all();
  }
  // Waits until a write is held (the writer thread is inside the store).
  void AwaitHeldWrite() {
    std::unique_lock<std::mutex> lock(m_);
    cv_.wait(lock, [&] { return waiting_ > 0; });
  }
  std::vector<std::string> log() {
    std::lock_guard<std::mutex> lock(m_);
    return log_;
  }
  std::thread::id writer() {
    std::lock_guard<std::mutex> lock(m_);
    return writer_;
  }
  std::atomic<bool> fail_views{false};

 private:
  void Wait() {
    std::unique_lock<std::mutex> lock(m_);
    ++waiting_;
    cv_.notify_all();
    cv_.wait(lock, [&] { return !held_; });
    --waiting_;
  }
  void Log(const std::string& line) {
    std::lock_guard<std::mutex> lock(m_);
    log_.push_back(line);
    writer_ = std::this_thread::get_id();
  }
  std::mutex m_;
  std::condition_variable cv_;
  bool held_ = false;
  int waiting_ = 0;
  std::vector<std::string> log_;
  std::thread::id writer_;
};

TEST(WriteBehindStoreTest, CommitsDetectsWritesOnItsOwnThreadInOrderWithLastSeenMerged) {
  RecordingStore store;
  ASSERT_OK(store.InsertObject(SmallObject(1)));
  ASSERT_OK(store.InsertObject(SmallObject(2)));
  WriteBehindStore writes(&store);
  store.Hold();  // the first write waits inside the store: the rest queue behind it
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(2), nullptr));
  store.AwaitHeldWrite();
  ASSERT_OK(writes.RecordSightings({SeenAt(1, 100), SeenAt(2, 100)}));
  ASSERT_OK(writes.RecordSightings({SeenAt(1, 300)}));
  ASSERT_OK(writes.RecordSightings({SeenAt(1, 200)}));  // older than the one queued: it loses
  View v2 = ViewWithId(2);
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(3), &v2));
  EXPECT_EQ(writes.stats().queued_views, 1);
  EXPECT_EQ(writes.stats().queued_sightings, 2);
  store.Release();
  writes.Flush();

  EXPECT_EQ(store.log(),
            (std::vector<std::string>{"insert 1/2", "replace 1/3<-2", "seen 1@300 2@100"}));
  EXPECT_NE(store.writer(), std::this_thread::get_id());
  const WriteBehindStore::Stats s = writes.stats();
  EXPECT_EQ(s.views_committed, 2);
  EXPECT_EQ(s.sightings_committed, 2);
  EXPECT_EQ(s.queued_views + s.queued_sightings, 0);
  StatusOr<std::vector<Object>> all = store.LoadAll();
  ASSERT_OK(all);
  ASSERT_EQ((*all)[0].views.size(), 2u);
  EXPECT_EQ((*all)[0].views[1].id, 3);
  EXPECT_EQ((*all)[0].last_seen->timestamp_ns, 300);
}

TEST(WriteBehindStoreTest, AnAcknowledgedWriteWaitsForWhatWasQueuedBeforeIt) {
  RecordingStore store;
  ASSERT_OK(store.InsertObject(SmallObject(1)));
  WriteBehindStore writes(&store);
  store.Hold();
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(2), nullptr));
  store.AwaitHeldWrite();
  ASSERT_OK(writes.RecordSightings({SeenAt(1, 100)}));
  std::atomic<bool> deleted{false};
  std::thread remover([&] {
    EXPECT_OK(writes.DeleteObject(1));
    deleted = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_FALSE(deleted) << "the delete overtook the object's queued writes";
  store.Release();
  remover.join();
  EXPECT_EQ(store.log(), (std::vector<std::string>{"insert 1/2", "seen 1@100", "delete 1"}));
}

TEST(WriteBehindStoreTest, AFullQueueRefusesTheViewAndCountsTheDrop) {
  RecordingStore store;
  ASSERT_OK(store.InsertObject(SmallObject(1)));
  WriteBehindStore writes(&store, /*view_capacity=*/2);
  store.Hold();
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(2), nullptr));  // taken by the writer, held
  store.AwaitHeldWrite();
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(3), nullptr));
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(4), nullptr));
  Status full = writes.AddGrownView(1, ViewWithId(5), nullptr);
  EXPECT_EQ(full.code(), StatusCode::kResourceExhausted) << full.ToString();
  EXPECT_OK(writes.RecordSightings({SeenAt(1, 100)}));  // last-seen still merges in
  EXPECT_EQ(writes.stats().dropped_views, 1);
  store.Release();
  writes.Flush();
  EXPECT_EQ(writes.stats().views_committed, 3);
  EXPECT_EQ(writes.stats().dropped_views, 1);
}

TEST(WriteBehindStoreTest, AViewTheStoreRefusesIsTakenBackAndItsReplacedViewRestored) {
  RecordingStore store;
  ASSERT_OK(store.InsertObject(SmallObject(1)));
  ASSERT_OK(store.InsertView(1, ViewWithId(2)));
  std::mutex m;
  std::condition_variable cv;
  std::vector<std::string> rollbacks;
  WriteBehindStore writes(&store);
  writes.SetRollback([&](int64_t object_id, int64_t view_id, const std::optional<View>& restore) {
    std::lock_guard<std::mutex> lock(m);
    rollbacks.push_back(std::to_string(object_id) + "/" + std::to_string(view_id) + " restore " +
                        (restore ? std::to_string(restore->id) : "-"));
    cv.notify_all();
  });
  store.fail_views = true;
  View v2 = ViewWithId(2);
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(3), &v2));  // replaces 2: refused
  writes.Flush();
  store.fail_views = false;
  // The engine, meanwhile, replaced the lost view 3 by 4: the store never had 3, so 4 is
  // inserted (and 2, which memory gets back, stays).
  View v3 = ViewWithId(3);
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(4), &v3));
  writes.Flush();
  {
    std::unique_lock<std::mutex> lock(m);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(10), [&] { return !rollbacks.empty(); }));
    EXPECT_EQ(rollbacks, (std::vector<std::string>{"1/3 restore 2"}));
  }
  EXPECT_EQ(writes.stats().failed, 1);
  const std::vector<std::string> log = store.log();
  ASSERT_EQ(log.size(), 3u);
  EXPECT_EQ(log[2], "insert 1/4");
  StatusOr<std::vector<Object>> all = store.LoadAll();
  ASSERT_OK(all);
  ASSERT_EQ((*all)[0].views.size(), 3u);  // 1, 2 and 4
}

TEST(WriteBehindStoreTest, StopCommitsWhatIsQueuedThenRefuses) {
  RecordingStore store;
  ASSERT_OK(store.InsertObject(SmallObject(1)));
  WriteBehindStore writes(&store);
  store.Hold();
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(2), nullptr));
  store.AwaitHeldWrite();
  ASSERT_OK(writes.AddGrownView(1, ViewWithId(3), nullptr));
  std::thread stopper([&] { writes.Stop(); });
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  store.Release();
  stopper.join();
  EXPECT_EQ(store.log(), (std::vector<std::string>{"insert 1/2", "insert 1/3"}));
  EXPECT_EQ(writes.AddGrownView(1, ViewWithId(4), nullptr).code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace reacq
