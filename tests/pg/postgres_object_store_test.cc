// The PostgreSQL store's own cases, on a real server (the cases shared with SQLite are in
// tests/server/sqlite_object_store_test.cc): two stores on one database as two servers would be,
// racing on a name and on the view cap; ids from the sequence; last-seen merged by time; the
// change log and its follower; a lost connection; statement_timeout and lock_timeout; the change
// log pruned, and a follower behind the prune reloading fully; a read-only database refused;
// --migrate and a role without DDL rights; the views' binary cursor; a restored database; an
// in-doubt commit.
#include "server/store/postgres_object_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <pqxx/pqxx>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

#include "tests/pg/pg_test_util.h"

namespace reacq {
namespace {

using ::testing::HasSubstr;

View MakeView(int64_t id, int num_keypoints, uint64_t seed, bool from_user) {
  cv::RNG rng(seed);
  View v;
  v.id = id;
  v.timestamp_ns = 1700000000000000000LL + id;
  v.camera_id = "cam";
  v.from_user = from_user;
  v.gesture = {{1.5, 2.25}, {300.125, 2}, {300, 200.5}, {1, 200}};
  v.teach_gesture_undistorted = v.gesture;
  v.image_width = 640;
  v.image_height = 480;
  for (int i = 0; i < num_keypoints; ++i) {
    v.points.emplace_back(rng.uniform(0.0, 640.0), rng.uniform(0.0, 480.0));
    v.points_undistorted.push_back(v.points.back());
  }
  v.descriptors.create(num_keypoints, 128, CV_8U);
  rng.fill(v.descriptors, cv::RNG::UNIFORM, 0, 256);
  return v;
}

Object MakeObject(int64_t id, const std::string& name) {
  Object o;
  o.id = id;
  o.name = name;
  o.created_ns = 1600000000000000000LL + id;
  o.views.push_back(MakeView(1, 20, static_cast<uint64_t>(id), true));
  o.next_view_id = 2;
  return o;
}

class PostgresStore : public ::testing::Test {
 protected:
  void SetUp() override {
    if (db_.uri().empty()) GTEST_SKIP() << "PostgreSQL is not available: " << db_.skip_reason();
  }
  std::unique_ptr<PostgresObjectStore> Open(const PostgresStoreOptions& options = {}) {
    auto store = PostgresObjectStore::Open(db_.uri(), options);
    EXPECT_TRUE(store.ok()) << store.status().ToString();
    return store.ok() ? std::move(*store) : nullptr;
  }
  testing::PgDatabase db_;
};

TEST_F(PostgresStore, ForeignTablesAreRefusedUntouched) {
  db_.Exec("CREATE TABLE objects (x integer)");
  auto store = PostgresObjectStore::Open(db_.uri());
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(store.status().message(), HasSubstr("not a Reacq object database"));
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM information_schema.tables WHERE table_name = "
                         "'schema_version'"),
            0);
}

TEST_F(PostgresStore, UnreachableServerIsUnavailableAndUriHelpers) {
  PostgresStoreOptions options;
  options.connect_timeout_s = 2;
  // Port 1 on loopback: nothing listens there.
  auto store = PostgresObjectStore::Open("postgresql://reacq:secret@127.0.0.1:1/reacq", options);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kUnavailable);
  EXPECT_THAT(store.status().message(), ::testing::Not(HasSubstr("secret")));
  EXPECT_TRUE(IsPostgresUri("postgres://a@b/c"));
  EXPECT_TRUE(IsPostgresUri("postgresql://a@b/c"));
  EXPECT_FALSE(IsPostgresUri("/var/lib/reacq/objects.db"));
  EXPECT_FALSE(IsPostgresUri("postgresql.db"));
  EXPECT_EQ(RedactPostgresUri("postgresql://u:pw@h:5/d"), "postgresql://u:***@h:5/d");
  EXPECT_EQ(RedactPostgresUri("postgresql://u@h/d"), "postgresql://u@h/d");
  EXPECT_EQ(PostgresObjectStore::Open("/tmp/x.db").status().code(), StatusCode::kInvalidArgument);
}

TEST_F(PostgresStore, ObjectIdsComeFromOneSequenceAndAreNeverReused) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  std::vector<int64_t> ids;
  for (int i = 0; i < 3; ++i) {
    for (ObjectStore* s :
         {static_cast<ObjectStore*>(a.get()), static_cast<ObjectStore*>(b.get())}) {
      auto id = s->NewObjectId(1);  // both engines would propose 1
      ASSERT_TRUE(id.ok()) << id.status().ToString();
      ids.push_back(*id);
    }
  }
  for (size_t i = 1; i < ids.size(); ++i) EXPECT_GT(ids[i], ids[i - 1]);
  // An id inserted by hand (a migration, a test) is skipped by the sequence.
  ASSERT_TRUE(a->InsertObject(MakeObject(100, "box")).ok());
  auto next = b->NewObjectId(1);
  ASSERT_TRUE(next.ok());
  EXPECT_GT(*next, 100);
  // A deleted object's id is not handed out again.
  ASSERT_TRUE(a->DeleteObject(100).ok());
  auto after = a->NewObjectId(1);
  ASSERT_TRUE(after.ok());
  EXPECT_GT(*after, *next);
}

TEST_F(PostgresStore, ConcurrentInsertsOfOneNameFromTwoServersLeaveExactlyOne) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  constexpr int kRounds = 10;
  for (int round = 0; round < kRounds; ++round) {
    const std::string name = "pallet " + std::to_string(round);
    std::atomic<int> ok{0}, exists{0}, other{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t) {
      PostgresObjectStore* s = (t % 2 == 0) ? a.get() : b.get();
      threads.emplace_back([&, s, t] {
        auto id = s->NewObjectId(1);
        if (!id.ok()) {
          ++other;
          return;
        }
        // Case differs between servers: still one name.
        Status st =
            s->InsertObject(MakeObject(*id, t % 2 ? name : "PALLET " + std::to_string(round)));
        if (st.ok()) {
          ++ok;
        } else if (st.code() == StatusCode::kAlreadyExists) {
          ++exists;
        } else {
          ++other;
          ADD_FAILURE() << st.ToString();
        }
      });
    }
    for (auto& t : threads) t.join();
    EXPECT_EQ(ok.load(), 1) << name;
    EXPECT_EQ(exists.load(), 3) << name;
    EXPECT_EQ(other.load(), 0);
  }
  auto loaded = a->LoadAll();
  ASSERT_TRUE(loaded.ok());
  EXPECT_EQ(loaded->size(), static_cast<size_t>(kRounds));
}

TEST_F(PostgresStore, ViewCapHoldsUnderConcurrentAugmentationFromTwoServers) {
  PostgresStoreOptions options;
  options.max_views = 5;
  auto a = Open(options);
  auto b = Open(options);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  std::atomic<int> added{0}, refused{0}, replaced{0};
  std::atomic<int> max_seen{0};
  std::atomic<bool> done{false};
  // Watches the count while the servers write: it never exceeds the cap, not even for a moment.
  std::thread watcher([&] {
    while (!done) {
      const int n =
          static_cast<int>(db_.QueryInt("SELECT count(*) FROM views WHERE object_id = 1"));
      int m = max_seen.load();
      while (n > m && !max_seen.compare_exchange_weak(m, n)) {
      }
    }
  });
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    PostgresObjectStore* s = (t % 2 == 0) ? a.get() : b.get();
    threads.emplace_back([&, s, t] {
      for (int i = 0; i < 15; ++i) {
        // Each "engine" picks the next id it believes is free, as Detect does.
        auto objects = s->LoadAll();
        if (!objects.ok() || objects->empty()) continue;
        const Object& o = (*objects)[0];
        View v = MakeView(o.next_view_id, 12, static_cast<uint64_t>(t * 100 + i), false);
        Status st;
        if (static_cast<int>(o.views.size()) >= options.max_views) {
          st = s->ReplaceView(1, v, o.views.back().id);
          if (st.ok()) ++replaced;
        } else {
          st = s->InsertView(1, v);
          if (st.ok()) ++added;
        }
        if (!st.ok()) {
          EXPECT_TRUE(st.code() == StatusCode::kAlreadyExists ||
                      st.code() == StatusCode::kFailedPrecondition ||
                      st.code() == StatusCode::kNotFound)
              << st.ToString();
          ++refused;
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  done = true;
  watcher.join();
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM views WHERE object_id = 1"), 5);
  EXPECT_LE(max_seen.load(), 5);
  EXPECT_EQ(added.load(), 4);  // 1 teach view + 4 = the cap
  EXPECT_GT(replaced.load(), 0);
  EXPECT_GT(refused.load(), 0);  // the races did happen
  // View ids stayed unique and increasing; the teach view was never replaced.
  auto loaded = a->LoadAll();
  ASSERT_TRUE(loaded.ok());
  ASSERT_EQ((*loaded)[0].views.size(), 5u);
  EXPECT_EQ((*loaded)[0].views[0].id, 1);
  // A user's view is not subject to the cap.
  View user = MakeView((*loaded)[0].next_view_id, 12, 999, true);
  EXPECT_TRUE(a->InsertView(1, user).ok());
  View auto_view = MakeView(user.id + 1, 12, 998, false);
  Status full = b->InsertView(1, auto_view);
  EXPECT_EQ(full.code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(full.message(), HasSubstr("max_views 5"));
}

TEST_F(PostgresStore, ReplaceViewIsOneTransaction) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  Object o = MakeObject(1, "box");
  o.views.push_back(MakeView(2, 15, 5, false));
  o.next_view_id = 3;
  ASSERT_TRUE(store->InsertObject(o).ok());
  // The replaced view is missing: nothing happens, the new view is not added.
  Status missing = store->ReplaceView(1, MakeView(3, 15, 6, false), 9);
  EXPECT_EQ(missing.code(), StatusCode::kNotFound);
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM views WHERE object_id = 1 AND view_id = 3"), 0);
  ASSERT_TRUE(store->ReplaceView(1, MakeView(3, 15, 6, false), 2).ok());
  auto loaded = store->LoadAll();
  ASSERT_TRUE(loaded.ok());
  ASSERT_EQ((*loaded)[0].views.size(), 2u);
  EXPECT_EQ((*loaded)[0].views[1].id, 3);
  EXPECT_EQ((*loaded)[0].next_view_id, 4);
  // A used id (2, replaced) is refused: view ids are never reused.
  EXPECT_EQ(store->InsertView(1, MakeView(2, 15, 7, false)).code(), StatusCode::kAlreadyExists);
}

TEST_F(PostgresStore, LastSeenIsMergedNewestWins) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  LastSeen newer;
  newer.timestamp_ns = 200;
  newer.camera_id = "a-front";
  newer.polygon = {{0, 0}, {1, 0}, {1, 1}};
  newer.confidence = 0.1;  // not exactly representable: round trip checked below
  LastSeen older = newer;
  older.timestamp_ns = 100;
  older.camera_id = "b-back";
  ASSERT_TRUE(a->UpdateLastSeenBatch({{1, newer, WorldEstimate{1, 2, 3, 0.3}}}).ok());
  // Server B's batch comes later but holds an older sighting: it loses, world estimate included.
  ASSERT_TRUE(b->UpdateLastSeenBatch({{1, older, WorldEstimate{9, 9, 9, 9}}}).ok());
  auto loaded = a->LoadAll();
  ASSERT_TRUE(loaded.ok());
  ASSERT_TRUE((*loaded)[0].last_seen.has_value());
  EXPECT_EQ((*loaded)[0].last_seen->timestamp_ns, 200);
  EXPECT_EQ((*loaded)[0].last_seen->camera_id, "a-front");
  EXPECT_EQ((*loaded)[0].last_seen->confidence, 0.1);
  ASSERT_TRUE((*loaded)[0].world.has_value());
  EXPECT_EQ((*loaded)[0].world->x_m, 1);
  EXPECT_EQ((*loaded)[0].world->heading_rad, 0.3);
  older.timestamp_ns = 300;
  ASSERT_TRUE(b->UpdateLastSeen(1, older, std::nullopt).ok());
  loaded = a->LoadAll();
  ASSERT_TRUE(loaded.ok());
  EXPECT_EQ((*loaded)[0].last_seen->camera_id, "b-back");
}

// Collects what a follower hands over.
struct Collected {
  std::mutex mutex;
  std::vector<StoreChange> changes;
  size_t size() {
    std::lock_guard<std::mutex> lock(mutex);
    return changes.size();
  }
  bool WaitFor(size_t n, double seconds) {
    const auto until = std::chrono::steady_clock::now() +
                       std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
    while (std::chrono::steady_clock::now() < until) {
      if (size() >= n) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return size() >= n;
  }
};

TEST_F(PostgresStore, FollowerAppliesOtherServersChangesInOrderAndSkipsItsOwn) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(b->LoadAll().ok());
  Collected got;
  b->StartFollowing([&](const StoreChange& c) {
    std::lock_guard<std::mutex> lock(got.mutex);
    got.changes.push_back(c);
  });
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  ASSERT_TRUE(got.WaitFor(1, 5.0));
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf("store change propagation (commit on A -> handed over on B): %.1f ms\n", ms);
  ASSERT_TRUE(b->InsertObject(MakeObject(2, "crate")).ok());  // B's own: not handed back
  ASSERT_TRUE(a->InsertView(1, MakeView(2, 12, 3, false)).ok());
  ASSERT_TRUE(a->ReplaceView(1, MakeView(3, 12, 4, false), 2).ok());
  ASSERT_TRUE(a->DeleteView(1, 3).ok());
  ASSERT_TRUE(a->RenameObject(1, "big box").ok());
  ASSERT_TRUE(a->DeleteObject(1).ok());
  ASSERT_TRUE(got.WaitFor(6, 5.0));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  std::lock_guard<std::mutex> lock(got.mutex);
  ASSERT_EQ(got.changes.size(), 6u);
  using K = StoreChange::Kind;
  const auto& c = got.changes;
  EXPECT_EQ(c[0].kind, K::kObjectAdded);
  ASSERT_TRUE(c[0].object.has_value());
  EXPECT_EQ(c[0].object->name, "box");
  EXPECT_EQ(c[0].object->views.size(), 1u);
  EXPECT_EQ(c[1].kind, K::kViewAdded);
  EXPECT_EQ(c[1].view_id, 2);
  EXPECT_EQ(c[2].kind, K::kViewAdded);
  EXPECT_EQ(c[2].replaced_view_id, 2);
  EXPECT_EQ(c[3].kind, K::kViewRemoved);
  EXPECT_EQ(c[3].view_id, 3);
  EXPECT_EQ(c[4].kind, K::kRenamed);
  EXPECT_EQ(c[4].name, "big box");
  EXPECT_EQ(c[5].kind, K::kObjectDeleted);
  for (size_t i = 1; i < c.size(); ++i) EXPECT_GT(c[i].seq, c[i - 1].seq);
}

TEST_F(PostgresStore, LostConnectionRefusesWritesThenResynchronises) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(b->LoadAll().ok());
  Collected got;
  std::atomic<int> lost{0}, back{0};
  b->StartFollowing(
      [&](const StoreChange& c) {
        std::lock_guard<std::mutex> lock(got.mutex);
        got.changes.push_back(c);
      },
      [&](bool connected) { ++(connected ? back : lost); });
  const auto wait_until = [](const std::function<bool()>& f, double seconds) {
    const auto until = std::chrono::steady_clock::now() +
                       std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
    while (!f() && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return f();
  };
  ASSERT_TRUE(wait_until([&] { return back.load() >= 1; }, 5.0));
  // Every connection of the database is cut, as when the network or PostgreSQL goes.
  db_.Exec(
      "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = "
      "current_database() AND pid <> pg_backend_pid()");
  // A's first write after the cut finds the connection dead: UNAVAILABLE, with a message.
  Status cut = a->InsertObject(MakeObject(1, "box"));
  EXPECT_EQ(cut.code(), StatusCode::kUnavailable) << cut.ToString();
  // Without a follower, A reconnects on its next write.
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  // B notices (follower), reconnects and catches up by sequence number: nothing lost.
  ASSERT_TRUE(wait_until([&] { return lost.load() >= 1 && back.load() >= 2; }, 10.0))
      << "lost " << lost.load() << " back " << back.load();
  ASSERT_TRUE(got.WaitFor(1, 5.0));
  EXPECT_TRUE(b->RenameObject(1, "box 2").ok());
  std::lock_guard<std::mutex> lock(got.mutex);
  EXPECT_EQ(got.changes[0].kind, StoreChange::Kind::kObjectAdded);
  EXPECT_EQ(got.changes[0].object_id, 1);
}

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// An operator's ALTER TABLE (an ACCESS EXCLUSIVE lock held by another session): a write waits at
// most lock_timeout, then fails UNAVAILABLE saying why, and works again once the lock is gone.
TEST_F(PostgresStore, ALockHeldByAnotherSessionFailsAWriteWithinLockTimeout) {
  PostgresStoreOptions options;
  options.lock_timeout_ms = 400;
  auto a = Open(options);
  ASSERT_NE(a, nullptr);
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  pqxx::connection other(db_.uri());
  auto tx = std::make_unique<pqxx::work>(other);
  tx->exec("LOCK TABLE objects IN ACCESS EXCLUSIVE MODE");
  const auto t0 = std::chrono::steady_clock::now();
  Status s = a->RenameObject(1, "crate");
  const double ms = MsSince(t0);
  std::printf("rename under another session's ACCESS EXCLUSIVE lock: %s after %.0f ms\n",
              s.ToString().c_str(), ms);
  EXPECT_EQ(s.code(), StatusCode::kUnavailable) << s.ToString();
  EXPECT_THAT(s.message(), HasSubstr("lock_timeout"));
  EXPECT_GE(ms, 350);
  EXPECT_LT(ms, 3000);
  tx->abort();
  tx.reset();
  EXPECT_TRUE(a->RenameObject(1, "crate").ok());
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM objects WHERE name = 'crate'"), 1);
}

// With lock_timeout off, statement_timeout bounds the same wait.
TEST_F(PostgresStore, StatementTimeoutBoundsAWriteWhenLockTimeoutIsOff) {
  PostgresStoreOptions options;
  options.lock_timeout_ms = 0;
  options.statement_timeout_ms = 500;
  auto a = Open(options);
  ASSERT_NE(a, nullptr);
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  pqxx::connection other(db_.uri());
  auto tx = std::make_unique<pqxx::work>(other);
  tx->exec("LOCK TABLE objects IN ACCESS EXCLUSIVE MODE");
  const auto t0 = std::chrono::steady_clock::now();
  Status s = a->RenameObject(1, "crate");
  const double ms = MsSince(t0);
  EXPECT_EQ(s.code(), StatusCode::kUnavailable) << s.ToString();
  EXPECT_THAT(s.message(), HasSubstr("statement_timeout"));
  EXPECT_GE(ms, 450);
  EXPECT_LT(ms, 3000);
  tx->abort();
  tx.reset();
  EXPECT_TRUE(a->RenameObject(1, "crate").ok());
}

// A stuck peer holding the change lock (every writer appends to the change log under it): the
// other servers' writes fail UNAVAILABLE within lock_timeout instead of queueing behind it.
TEST_F(PostgresStore, AStuckPeerHoldingTheChangeLockFailsWritesWithinLockTimeout) {
  PostgresStoreOptions options;
  options.lock_timeout_ms = 300;
  auto a = Open(options);
  ASSERT_NE(a, nullptr);
  pqxx::connection peer(db_.uri());
  pqxx::nontransaction n(peer);
  n.exec("SELECT pg_advisory_lock(5931597235610994481)");  // kChangeLockKey, "RQDBCHG1"
  const auto t0 = std::chrono::steady_clock::now();
  Status s = a->InsertObject(MakeObject(1, "box"));
  const double ms = MsSince(t0);
  EXPECT_EQ(s.code(), StatusCode::kUnavailable) << s.ToString();
  EXPECT_LT(ms, 3000);
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM objects"), 0);  // rolled back whole
  n.exec("SELECT pg_advisory_unlock(5931597235610994481)");
  EXPECT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
}

// Pruning deletes only changes older than the retention; a follower whose position was pruned
// (it was away) reloads every object instead of resuming with a gap, then follows again.
TEST_F(PostgresStore, AFollowerBehindAPrunedChangeLogReloadsFully) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  ASSERT_TRUE(b->LoadAll().ok());  // b holds box, at this position
  ASSERT_TRUE(a->InsertObject(MakeObject(2, "crate")).ok());
  ASSERT_TRUE(a->RenameObject(1, "big box").ok());
  ASSERT_TRUE(a->DeleteObject(2).ok());
  ASSERT_TRUE(a->InsertObject(MakeObject(3, "cup")).ok());
  const int64_t before = db_.QueryInt("SELECT count(*) FROM changes");
  // A retention of an hour keeps them all.
  StatusOr<int64_t> kept = a->PruneChanges(3600);
  ASSERT_TRUE(kept.ok()) << kept.status().ToString();
  EXPECT_EQ(*kept, 0);
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM changes"), before);
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  StatusOr<int64_t> pruned = a->PruneChanges(1);
  ASSERT_TRUE(pruned.ok()) << pruned.status().ToString();
  EXPECT_EQ(*pruned, before);
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM changes WHERE kind <> 'pruned'"), 0);

  Collected got;
  std::mutex m;
  std::vector<std::vector<Object>> reloads;
  b->StartFollowing(
      [&](const StoreChange& c) {
        std::lock_guard<std::mutex> lock(got.mutex);
        got.changes.push_back(c);
      },
      nullptr, std::nullopt,
      [&](std::vector<Object> objects) {
        std::lock_guard<std::mutex> lock(m);
        reloads.push_back(std::move(objects));
      });
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (b->full_reloads() == 0 && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(b->full_reloads(), 1);
  {
    std::lock_guard<std::mutex> lock(m);
    ASSERT_EQ(reloads.size(), 1u);
    std::vector<std::string> names;
    for (const Object& o : reloads[0]) names.push_back(o.name);
    EXPECT_THAT(names, ::testing::ElementsAre("big box", "cup"));  // crate deleted meanwhile
  }
  EXPECT_EQ(got.size(), 0u);  // nothing handed over as changes: they were lost
  // Following goes on from the reload's position.
  ASSERT_TRUE(a->InsertObject(MakeObject(4, "mug")).ok());
  ASSERT_TRUE(got.WaitFor(1, 5.0));
  {
    std::lock_guard<std::mutex> lock(got.mutex);
    ASSERT_TRUE(got.changes[0].object.has_value());
    EXPECT_EQ(got.changes[0].object->name, "mug");
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(b->full_reloads(), 1);
}

// A follower that has applied everything does not reload when older changes are pruned, and a
// server that loads after a prune starts from the marker without reloading either.
TEST_F(PostgresStore, AnUpToDateFollowerDoesNotReloadAfterAPrune) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(b->LoadAll().ok());
  Collected got;
  b->StartFollowing(
      [&](const StoreChange& c) {
        std::lock_guard<std::mutex> lock(got.mutex);
        got.changes.push_back(c);
      },
      nullptr, std::nullopt, [](std::vector<Object>) {});
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  ASSERT_TRUE(a->InsertObject(MakeObject(2, "crate")).ok());
  ASSERT_TRUE(got.WaitFor(2, 5.0));
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  ASSERT_TRUE(a->PruneChanges(1).ok());
  ASSERT_TRUE(a->InsertObject(MakeObject(3, "cup")).ok());
  ASSERT_TRUE(got.WaitFor(3, 5.0));
  EXPECT_EQ(b->full_reloads(), 0);
  auto c = Open();
  ASSERT_NE(c, nullptr);
  StatusOr<std::vector<Object>> loaded = c->LoadAll();
  ASSERT_TRUE(loaded.ok());
  EXPECT_EQ(loaded->size(), 3u);
  c->StartFollowing([](const StoreChange&) {}, nullptr, std::nullopt, [](std::vector<Object>) {});
  ASSERT_TRUE(a->InsertObject(MakeObject(4, "mug")).ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(c->full_reloads(), 0);
  EXPECT_EQ(c->applied_seq(), db_.QueryInt("SELECT max(seq) FROM changes"));
}

// target_session_attrs=read-write: a read-only server (as a hot standby is) is refused when
// connecting, UNAVAILABLE, instead of being accepted and failing every write; once it is
// writable again (a promotion), the store connects and writes.
TEST_F(PostgresStore, AReadOnlyServerIsRefusedAtConnectionUntilItIsWritable) {
  auto a = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  db_.Exec("ALTER DATABASE " + db_.name() + " SET default_transaction_read_only = on");
  auto refused = PostgresObjectStore::Open(db_.uri());
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kUnavailable) << refused.status().ToString();
  EXPECT_THAT(refused.status().message(), HasSubstr("read-only"));
  // The running store's session is cut (as a failover does): its reconnect is refused too, and
  // its writes fail UNAVAILABLE, not INTERNAL.
  db_.Exec(
      "SET TRANSACTION READ WRITE; SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
      "WHERE datname = current_database() AND pid <> pg_backend_pid()");
  for (int i = 0; i < 2; ++i) {
    Status s = a->RenameObject(1, "crate");
    EXPECT_EQ(s.code(), StatusCode::kUnavailable) << s.ToString();
  }
  db_.Exec("SET TRANSACTION READ WRITE; ALTER DATABASE " + db_.name() +
           " RESET default_transaction_read_only");
  EXPECT_TRUE(a->RenameObject(1, "crate").ok());
  EXPECT_TRUE(PostgresObjectStore::Open(db_.uri()).ok());
}

// LoadAll reads the views through a binary cursor, 256 rows a fetch: more views than one fetch,
// over several objects, come back exactly (ids, points, descriptors), and an object's own read
// (the follower's) in the same transaction as another works too. Prints LoadAll's time next to
// the old form's (one text result, bytea as hex) on the same rows: a figure, not asserted.
TEST_F(PostgresStore, LoadAllStreamsEveryViewExactlyThroughABinaryCursor) {
  auto a = Open();
  ASSERT_NE(a, nullptr);
  std::vector<Object> want;
  int64_t total_views = 0;
  for (int64_t id = 1; id <= 3; ++id) {
    Object o = MakeObject(id, "object " + std::to_string(id));
    o.views[0] = MakeView(1, 400, static_cast<uint64_t>(id * 1000), true);
    ASSERT_TRUE(a->InsertObject(o).ok());
    for (int64_t v = 2; v <= 110; ++v) {
      View view = MakeView(v, 400, static_cast<uint64_t>(id * 1000 + v), false);
      ASSERT_TRUE(a->InsertView(id, view).ok());
      o.views.push_back(view);
    }
    total_views += static_cast<int64_t>(o.views.size());
    want.push_back(o);
  }
  ASSERT_GT(total_views, 256);
  auto b = Open();
  ASSERT_NE(b, nullptr);
  auto t0 = std::chrono::steady_clock::now();
  StatusOr<std::vector<Object>> got = b->LoadAll();
  const double load_ms = MsSince(t0);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ASSERT_EQ(got->size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    const Object& w = want[i];
    const Object& g = (*got)[i];
    EXPECT_EQ(g.id, w.id);
    EXPECT_EQ(g.name, w.name);
    ASSERT_EQ(g.views.size(), w.views.size()) << g.name;
    for (size_t v = 0; v < w.views.size(); ++v) {
      EXPECT_EQ(g.views[v].id, w.views[v].id);
      EXPECT_EQ(g.views[v].points, w.views[v].points);
      EXPECT_EQ(cv::norm(g.views[v].descriptors, w.views[v].descriptors, cv::NORM_INF), 0);
    }
    EXPECT_EQ(g.next_view_id, w.views.back().id + 1);
  }
  // The old form, on the same rows: one result, bytea as hex text, decoded by libpqxx.
  t0 = std::chrono::steady_clock::now();
  pqxx::connection c(db_.uri());
  pqxx::work tx(c);
  size_t bytes = 0;
  for (const pqxx::row& r : tx.exec("SELECT object_id, view_id, data FROM views ORDER BY 1, 2")) {
    bytes += pqxx::binarystring(r[2]).size();
  }
  const double hex_ms = MsSince(t0);
  std::printf("LoadAll of %lld views (%.1f MB of view blobs): %.0f ms (binary cursor); the same "
              "rows as one hex result: %.0f ms (query and decode only)\n",
              static_cast<long long>(total_views), static_cast<double>(bytes) / 1e6, load_ms,
              hex_ms);
}

// reacq-server --migrate: the owner brings an empty database to the schema version (again: a
// no-op); a serving role with only DML rights (granted as default privileges, as
// deploy/README.md says) cannot create the schema and is told to run --migrate, and serves once
// it ran. A newer schema is refused by both.
TEST_F(PostgresStore, MigrateAsTheOwnerThenServeAsARoleWithoutDdlRights) {
  const std::string role = "srv_" + db_.name();
  db_.Exec("CREATE ROLE " + role + " LOGIN");
  db_.Exec("ALTER DEFAULT PRIVILEGES IN SCHEMA public GRANT SELECT, INSERT, UPDATE, DELETE ON "
           "TABLES TO " + role + "; ALTER DEFAULT PRIVILEGES IN SCHEMA public GRANT USAGE, "
           "SELECT ON SEQUENCES TO " + role);
  std::string serving = db_.uri();
  const size_t at = serving.find("postgres@");
  ASSERT_NE(at, std::string::npos) << serving;
  serving.replace(at, std::string("postgres@").size(), role + "@");

  auto refused = PostgresObjectStore::Open(serving);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kFailedPrecondition) << refused.status().ToString();
  EXPECT_THAT(refused.status().message(), HasSubstr("--migrate"));
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM pg_tables WHERE schemaname = 'public'"), 0);

  StatusOr<PostgresObjectStore::Migrated> m = PostgresObjectStore::Migrate(db_.uri());
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->from, 0);
  EXPECT_EQ(m->to, PostgresObjectStore::kSchemaVersion);
  m = PostgresObjectStore::Migrate(db_.uri());
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->from, PostgresObjectStore::kSchemaVersion);
  EXPECT_EQ(m->to, PostgresObjectStore::kSchemaVersion);

  {
    auto a = PostgresObjectStore::Open(serving);
    ASSERT_TRUE(a.ok()) << a.status().ToString();
    auto b = PostgresObjectStore::Open(serving);
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    ASSERT_TRUE((*b)->LoadAll().ok());
    Collected got;
    (*b)->StartFollowing([&](const StoreChange& c) {
      std::lock_guard<std::mutex> lock(got.mutex);
      got.changes.push_back(c);
    });
    StatusOr<int64_t> id = (*a)->NewObjectId(0);
    ASSERT_TRUE(id.ok()) << id.status().ToString();
    EXPECT_TRUE((*a)->InsertObject(MakeObject(*id, "box")).ok());
    EXPECT_TRUE((*a)->InsertView(*id, MakeView(2, 12, 3, false)).ok());
    EXPECT_TRUE((*a)->RenameObject(*id, "crate").ok());
    EXPECT_TRUE(got.WaitFor(3, 5.0));
    StatusOr<int64_t> pruned = (*a)->PruneChanges(3600);
    EXPECT_TRUE(pruned.ok()) << pruned.status().ToString();
    EXPECT_TRUE((*a)->DeleteObject(*id).ok());
    // The serving role cannot change the schema.
    EXPECT_THROW(
        {
          pqxx::connection c(serving);
          pqxx::work tx(c);
          tx.exec("ALTER TABLE objects ADD COLUMN x integer");
        },
        pqxx::insufficient_privilege);
  }
  db_.Exec("UPDATE schema_version SET version = 99");
  EXPECT_EQ(PostgresObjectStore::Migrate(db_.uri()).status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(PostgresObjectStore::Open(serving).status().code(), StatusCode::kFailedPrecondition);
  db_.Exec("DROP OWNED BY " + role);
  db_.Exec("DROP ROLE " + role);
}

// The versioned steps on older databases: version 1 (made here as the current schema without
// its epoch and cameras tables, which is what version 1 was) and version 2 (without cameras). A
// server is refused saying to run --migrate; --migrate brings each to the current version with
// its data (an epoch made, the cameras table there); it then opens.
TEST_F(PostgresStore, MigrateBringsOlderDatabasesToTheCurrentVersion) {
  ASSERT_TRUE(PostgresObjectStore::Migrate(db_.uri()).ok());
  {
    auto a = Open();
    ASSERT_NE(a, nullptr);
    ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  }
  struct Older {
    int version;
    const char* sql;
  };
  for (const Older& older :
       {Older{1, "DROP TABLE database_epoch; DROP TABLE cameras; UPDATE schema_version SET "
                 "version = 1"},
        Older{2, "DROP TABLE cameras; UPDATE schema_version SET version = 2"}}) {
    SCOPED_TRACE("from version " + std::to_string(older.version));
    db_.Exec(older.sql);
    auto old = PostgresObjectStore::Open(db_.uri());
    ASSERT_FALSE(old.ok());
    EXPECT_EQ(old.status().code(), StatusCode::kFailedPrecondition);
    EXPECT_THAT(old.status().message(), HasSubstr("--migrate"));
    StatusOr<PostgresObjectStore::Migrated> m = PostgresObjectStore::Migrate(db_.uri());
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    EXPECT_EQ(m->from, older.version);
    EXPECT_EQ(m->to, PostgresObjectStore::kSchemaVersion);
    EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM database_epoch WHERE length(epoch) = 36"), 1);
    EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM cameras"), 0);
    auto a = Open();
    ASSERT_NE(a, nullptr);
    StatusOr<std::vector<Object>> loaded = a->LoadAll();
    ASSERT_TRUE(loaded.ok());
    ASSERT_EQ(loaded->size(), 1u);  // the data came through the steps
    EXPECT_EQ((*loaded)[0].name, "box");
  }
}

// Camera calibrations are stored and shared: saved on one server (replacing the camera's
// previous one), loaded by a server that starts, and announced to one that follows.
TEST_F(PostgresStore, CameraCalibrationsAreSharedThroughTheDatabase) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(b->LoadAll().ok());
  std::mutex m;
  std::condition_variable cv;
  std::vector<StoreChange> got;
  b->StartFollowing([&](const StoreChange& c) {
    std::lock_guard<std::mutex> lock(m);
    got.push_back(c);
    cv.notify_all();
  });
  CameraCalibration first;
  first.fx = 500;
  first.fy = 501;
  first.cx = 320;
  first.cy = 240;
  CameraCalibration second = first;
  second.fx = 610.5;
  second.distortion = {-0.25, 0.1, 0.001, -0.002, 0.03};
  ASSERT_TRUE(a->SaveCamera("front", first).ok());
  ASSERT_TRUE(a->SaveCamera("front", second).ok());
  ASSERT_TRUE(a->SaveCamera("rear", first).ok());
  {
    std::unique_lock<std::mutex> lock(m);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(10), [&] { return got.size() >= 3; }));
    for (const StoreChange& c : got) {
      EXPECT_EQ(c.kind, StoreChange::Kind::kCameraRegistered);
      ASSERT_TRUE(c.camera.has_value());
    }
    EXPECT_EQ(got[0].name, "front");
    EXPECT_EQ(got[2].name, "rear");
    // Read when applied: the calibration as stored then (the second, for both of front's).
    EXPECT_TRUE(SameCalibration(*got[1].camera, second));
  }
  StatusOr<std::vector<CameraRecord>> cameras = Open()->LoadCameras();
  ASSERT_TRUE(cameras.ok()) << cameras.status().ToString();
  ASSERT_EQ(cameras->size(), 2u);
  EXPECT_EQ((*cameras)[0].camera_id, "front");
  EXPECT_TRUE(SameCalibration((*cameras)[0].calibration, second));
  EXPECT_EQ((*cameras)[1].camera_id, "rear");
  EXPECT_TRUE(SameCalibration((*cameras)[1].calibration, first));
}

// A restore that lost commits: with the epoch changed (as deploy/README.md says to do after a
// restore), a following server reloads and drops what the database no longer has; without it,
// a change log that ends before the server's position makes it reload all the same.
TEST_F(PostgresStore, ARestoredDatabaseIsReloadedNotFollowed) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(b->LoadAll().ok());
  Collected got;
  std::mutex m;
  std::vector<std::vector<Object>> reloads;
  b->StartFollowing(
      [&](const StoreChange& c) {
        std::lock_guard<std::mutex> lock(got.mutex);
        got.changes.push_back(c);
      },
      nullptr, std::nullopt,
      [&](std::vector<Object> objects) {
        std::lock_guard<std::mutex> lock(m);
        reloads.push_back(std::move(objects));
      });
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  ASSERT_TRUE(a->InsertObject(MakeObject(2, "crate")).ok());
  ASSERT_TRUE(got.WaitFor(2, 5.0));
  const auto wait_reloads = [&](int64_t n) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(15);
    while (b->full_reloads() < n && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return b->full_reloads() >= n;
  };
  // 1. "Restored" to before crate, the epoch changed, every connection cut (as a restore does).
  db_.Exec("DELETE FROM objects WHERE id = 2; DELETE FROM changes WHERE object_id = 2; "
           "UPDATE database_epoch SET epoch = gen_random_uuid()::text");
  db_.Exec(
      "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = "
      "current_database() AND pid <> pg_backend_pid()");
  ASSERT_TRUE(wait_reloads(1));
  {
    std::lock_guard<std::mutex> lock(m);
    ASSERT_EQ(reloads.size(), 1u);
    ASSERT_EQ(reloads[0].size(), 1u);
    EXPECT_EQ(reloads[0][0].name, "box");
  }
  // Following goes on after the reload. (A, with no follower, finds its connection cut on its
  // first write, UNAVAILABLE, and reconnects on the next.)
  Status cut = a->InsertObject(MakeObject(3, "cup"));
  if (!cut.ok()) {
    EXPECT_EQ(cut.code(), StatusCode::kUnavailable) << cut.ToString();
    ASSERT_TRUE(a->InsertObject(MakeObject(3, "cup")).ok());
  }
  ASSERT_TRUE(got.WaitFor(3, 5.0));
  // 2. The same without changing the epoch, and with no connection cut: the change log now ends
  //    before b's position, noticed by the periodic check (every 5 s).
  db_.Exec("DELETE FROM objects WHERE id = 3; DELETE FROM changes WHERE object_id = 3");
  ASSERT_TRUE(wait_reloads(2));
  {
    std::lock_guard<std::mutex> lock(m);
    ASSERT_EQ(reloads.size(), 2u);
    ASSERT_EQ(reloads[1].size(), 1u);
    EXPECT_EQ(reloads[1][0].name, "box");
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  EXPECT_EQ(b->full_reloads(), 2);  // and not again and again
}

// An in-doubt commit: the connection breaks after COMMIT was sent and before its answer came
// (simulated by the test hook throwing pqxx::in_doubt_error right after a real commit). The
// caller is told UNAVAILABLE and changes nothing in memory, but the database has the change:
// the store's own follower skips its own changes, so without a reload this server would never
// hold it. It reloads everything at its reconnect, once; a reload is what applies it.
TEST_F(PostgresStore, AnInDoubtCommitIsReloadedAtTheReconnect) {
  std::atomic<bool> break_next{false};
  PostgresStoreOptions options;
  options.after_commit_for_test = [&](const std::string&) {
    if (break_next.exchange(false)) throw pqxx::in_doubt_error("connection lost during COMMIT");
  };
  auto a = Open(options);
  ASSERT_NE(a, nullptr);
  ASSERT_TRUE(a->LoadAll().ok());
  std::mutex m;
  std::vector<std::vector<Object>> reloads;
  std::atomic<int> own_applied{0};
  a->StartFollowing([&](const StoreChange&) { ++own_applied; }, nullptr, std::nullopt,
                    [&](std::vector<Object> objects) {
                      std::lock_guard<std::mutex> lock(m);
                      reloads.push_back(std::move(objects));
                    });
  ASSERT_TRUE(a->InsertObject(MakeObject(1, "box")).ok());
  break_next = true;
  Status in_doubt = a->InsertView(1, MakeView(2, 20, 7, false));
  EXPECT_EQ(in_doubt.code(), StatusCode::kUnavailable) << in_doubt.ToString();
  EXPECT_THAT(in_doubt.message(), HasSubstr("may or may not have happened"));
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(15);
  while (a->full_reloads() < 1 && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_EQ(a->full_reloads(), 1);
  {
    std::lock_guard<std::mutex> lock(m);
    ASSERT_EQ(reloads.size(), 1u);
    ASSERT_EQ(reloads[0].size(), 1u);
    ASSERT_EQ(reloads[0][0].views.size(), 2u) << "the in-doubt view is not in the reload";
    EXPECT_EQ(reloads[0][0].views[1].id, 2);
  }
  // Writes work again, and there is no second reload.
  const auto writable = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  Status s = a->RenameObject(1, "left box");
  while (!s.ok() && std::chrono::steady_clock::now() < writable) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    s = a->RenameObject(1, "left box");
  }
  EXPECT_TRUE(s.ok()) << s.ToString();
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  EXPECT_EQ(a->full_reloads(), 1);
  EXPECT_EQ(own_applied.load(), 0);  // its own changes are still not applied from the log
}

}  // namespace
}  // namespace reacq
