// The ObjectStore conformance cases run on both stores (SQLite, and PostgreSQL on a real server:
// tests/pg/pg_test_util.h), parameterised; the file-level cases are SQLite's own.
#include "server/store/sqlite_object_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "core/engine/reacquirer.h"
#include "server/store/postgres_object_store.h"
#include "tests/pg/pg_test_util.h"
#include "tests/server/test_util.h"

namespace reacq {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;

View MakeView(int64_t id, int num_keypoints, uint64_t seed, bool with_pose) {
  cv::RNG rng(seed);
  View v;
  v.id = id;
  v.timestamp_ns = 1700000000000000000LL + id;
  v.camera_id = "cam-" + std::to_string(seed);
  v.from_user = id == 1;
  v.gesture = {{1.5, 2.25}, {300.125, 2}, {300, 200.5}, {1, 200}};
  v.teach_gesture_undistorted = {{1.4, 2.2}, {300.1, 2.1}, {299.9, 200.4}, {1.1, 199.9}};
  v.teach_from_view = Homography(1.1, 0.01, -3.5, 0.002, 0.95, 7.25, 1e-5, -2e-5, 1.0);
  if (with_pose) {
    Pose6D p;
    p.x_m = 1.5;
    p.y_m = -2.25;
    p.z_m = 0.125;
    p.roll_rad = 0.01;
    p.pitch_rad = -0.02;
    p.yaw_rad = 3.0;
    v.robot_pose = p;
  }
  v.image_width = 640;
  v.image_height = 480;
  for (int i = 0; i < num_keypoints; ++i) {
    v.points.emplace_back(rng.uniform(0.0, 640.0), rng.uniform(0.0, 480.0));
    v.points_undistorted.emplace_back(v.points.back().x + 0.5, v.points.back().y - 0.25);
  }
  v.descriptors.create(num_keypoints, 128, CV_8U);
  rng.fill(v.descriptors, cv::RNG::UNIFORM, 0, 256);
  v.scale_to_teach = 1.0 / (1.0 + static_cast<double>(id));
  return v;
}

Object MakeObject(int64_t id, const std::string& name, int num_views) {
  Object o;
  o.id = id;
  o.name = name;
  o.created_ns = 1600000000000000000LL + id;
  for (int i = 1; i <= num_views; ++i) {
    o.views.push_back(MakeView(i, 30 + 7 * i, static_cast<uint64_t>(id * 100 + i), i % 2 == 0));
  }
  o.next_view_id = num_views + 1;
  return o;
}

void ExpectSameView(const View& a, const View& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.timestamp_ns, b.timestamp_ns);
  EXPECT_EQ(a.camera_id, b.camera_id);
  EXPECT_EQ(a.from_user, b.from_user);
  EXPECT_EQ(a.gesture, b.gesture);
  EXPECT_EQ(a.teach_gesture_undistorted, b.teach_gesture_undistorted);
  for (int i = 0; i < 9; ++i) EXPECT_EQ(a.teach_from_view.val[i], b.teach_from_view.val[i]);
  ASSERT_EQ(a.robot_pose.has_value(), b.robot_pose.has_value());
  if (a.robot_pose) {
    EXPECT_EQ(a.robot_pose->x_m, b.robot_pose->x_m);
    EXPECT_EQ(a.robot_pose->yaw_rad, b.robot_pose->yaw_rad);
    EXPECT_EQ(a.robot_pose->pitch_rad, b.robot_pose->pitch_rad);
  }
  EXPECT_EQ(a.image_width, b.image_width);
  EXPECT_EQ(a.image_height, b.image_height);
  EXPECT_EQ(a.points, b.points);
  EXPECT_EQ(a.points_undistorted, b.points_undistorted);
  ASSERT_EQ(a.descriptors.size(), b.descriptors.size());
  ASSERT_EQ(a.descriptors.type(), b.descriptors.type());
  EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_INF), 0.0);
  EXPECT_EQ(a.scale_to_teach, b.scale_to_teach);
}

std::unique_ptr<SqliteObjectStore> OpenOrDie(const std::string& path,
                                             const SqliteStoreOptions& options = {}) {
  auto store = SqliteObjectStore::Open(path, options);
  EXPECT_TRUE(store.ok()) << store.status().ToString();
  return store.ok() ? std::move(*store) : nullptr;
}

// Runs SQL on the file with a separate connection (as a sqlite3 shell would).
void ExecRaw(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
      << (error ? error : "");
  sqlite3_free(error);
  sqlite3_close(db);
}

// ---- the two stores behind one set of cases -------------------------------------------------

class Backend {
 public:
  virtual ~Backend() = default;
  // "" when usable, else why the case is skipped.
  virtual std::string SkipReason() const { return ""; }
  // Opens (again) the same database.
  virtual StatusOr<std::unique_ptr<ObjectStore>> TryOpen() = 0;
  std::unique_ptr<ObjectStore> Open() {
    auto store = TryOpen();
    EXPECT_TRUE(store.ok()) << store.status().ToString();
    return store.ok() ? std::move(*store) : nullptr;
  }
  // Raw SQL on the database through a connection of its own (as a shell would).
  virtual void Exec(const std::string& sql) = 0;
  virtual int64_t QueryInt(const std::string& sql) = 0;
  // SQL that breaks the stored blob of one view.
  virtual std::string CorruptViewSql(int64_t object_id, int64_t view_id) const = 0;
  // The schema version this build's store writes.
  virtual int SchemaVersion() const = 0;
};

class SqliteBackend : public Backend {
 public:
  StatusOr<std::unique_ptr<ObjectStore>> TryOpen() override {
    auto s = SqliteObjectStore::Open(path_);
    if (!s.ok()) return s.status();
    return std::unique_ptr<ObjectStore>(std::move(*s));
  }
  void Exec(const std::string& sql) override { ExecRaw(path_, sql); }
  int64_t QueryInt(const std::string& sql) override {
    sqlite3* db = nullptr;
    EXPECT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK);
    int64_t v = -1;
    if (sqlite3_step(stmt) == SQLITE_ROW) v = sqlite3_column_int64(stmt, 0);
    sqlite3_finalize(stmt);
    sqlite3_close(db);
    return v;
  }
  std::string CorruptViewSql(int64_t object_id, int64_t view_id) const override {
    return "UPDATE views SET data = x'0102' WHERE object_id = " +
           std::to_string(object_id) + " AND view_id = " + std::to_string(view_id);
  }
  int SchemaVersion() const override { return SqliteObjectStore::kSchemaVersion; }

 private:
  TempDir dir_;
  std::string path_ = dir_.File("objects.db");
};

class PostgresBackend : public Backend {
 public:
  std::string SkipReason() const override {
    return db_.uri().empty() ? "PostgreSQL is not available: " + db_.skip_reason() : "";
  }
  StatusOr<std::unique_ptr<ObjectStore>> TryOpen() override {
    auto s = PostgresObjectStore::Open(db_.uri());
    if (!s.ok()) return s.status();
    return std::unique_ptr<ObjectStore>(std::move(*s));
  }
  void Exec(const std::string& sql) override { db_.Exec(sql); }
  int64_t QueryInt(const std::string& sql) override { return db_.QueryInt(sql); }
  std::string CorruptViewSql(int64_t object_id, int64_t view_id) const override {
    return "UPDATE views SET data = '\\x0102'::bytea WHERE object_id = " +
           std::to_string(object_id) + " AND view_id = " + std::to_string(view_id);
  }
  int SchemaVersion() const override { return PostgresObjectStore::kSchemaVersion; }

 private:
  testing::PgDatabase db_;
};

class ObjectStoreConformance : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (GetParam() == "sqlite") {
      backend_ = std::make_unique<SqliteBackend>();
    } else {
      backend_ = std::make_unique<PostgresBackend>();
    }
    const std::string why = backend_->SkipReason();
    if (!why.empty()) GTEST_SKIP() << why;
  }
  std::unique_ptr<ObjectStore> Open() { return backend_->Open(); }
  std::unique_ptr<Backend> backend_;
};

INSTANTIATE_TEST_SUITE_P(Stores, ObjectStoreConformance, ::testing::Values("sqlite", "postgres"),
                         [](const ::testing::TestParamInfo<std::string>& param) {
                           return param.param;
                         });

TEST(SqliteObjectStore, CreatesFileDirectoriesSchemaAndWalMode) {
  TempDir dir;
  const std::string path = dir.File("a/b/objects.db");
  auto store = OpenOrDie(path);
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(std::filesystem::exists(path));
  auto mode = store->JournalMode();
  ASSERT_TRUE(mode.ok());
  EXPECT_EQ(*mode, "wal");
  auto objects = store->LoadAll();
  ASSERT_TRUE(objects.ok()) << objects.status().ToString();
  EXPECT_TRUE(objects->empty());
}

TEST_P(ObjectStoreConformance, RoundTripsEveryFieldAcrossReopen) {
  Object a = MakeObject(3, "tire pallet", 3);
  Object b = MakeObject(7, "crate", 1);
  LastSeen seen;
  seen.timestamp_ns = 42;
  seen.camera_id = "front";
  seen.polygon = {{1, 2}, {3, 4}, {5, 6.5}};
  seen.confidence = 0.625;
  seen.view_id = 2;
  seen.robot_pose = a.views[1].robot_pose;
  const WorldEstimate world{10.5, -3.25, 0.5, 1.25};
  {
    auto store = Open();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->InsertObject(a).ok());
    ASSERT_TRUE(store->InsertObject(b).ok());
    ASSERT_TRUE(store->UpdateLastSeen(3, seen, world).ok());
  }
  auto store = Open();
  ASSERT_NE(store, nullptr);
  auto loaded = store->LoadAll();
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  ASSERT_EQ(loaded->size(), 2u);
  const Object& la = (*loaded)[0];
  EXPECT_EQ(la.id, 3);
  EXPECT_EQ(la.name, "tire pallet");
  EXPECT_EQ(la.created_ns, a.created_ns);
  EXPECT_EQ(la.next_view_id, 4);
  ASSERT_EQ(la.views.size(), 3u);
  for (size_t i = 0; i < 3; ++i) ExpectSameView(la.views[i], a.views[i]);
  ASSERT_TRUE(la.last_seen.has_value());
  EXPECT_EQ(la.last_seen->camera_id, "front");
  EXPECT_EQ(la.last_seen->polygon, seen.polygon);
  EXPECT_EQ(la.last_seen->confidence, 0.625);
  EXPECT_EQ(la.last_seen->view_id, 2);
  ASSERT_TRUE(la.last_seen->robot_pose.has_value());
  EXPECT_EQ(la.last_seen->robot_pose->y_m, -2.25);
  ASSERT_TRUE(la.world.has_value());
  EXPECT_EQ(la.world->x_m, 10.5);
  EXPECT_EQ(la.world->heading_rad, 1.25);
  const Object& lb = (*loaded)[1];
  EXPECT_EQ(lb.id, 7);
  EXPECT_FALSE(lb.last_seen.has_value());
  EXPECT_FALSE(lb.world.has_value());
  ASSERT_EQ(lb.views.size(), 1u);
  EXPECT_FALSE(lb.views[0].robot_pose.has_value());
}

// Camera calibrations survive a reopen (a restarted server has them), the newest replacing
// the camera's previous one, every parameter exact.
TEST_P(ObjectStoreConformance, CameraCalibrationsRoundTripAcrossReopen) {
  CameraCalibration front;
  front.fx = 612.25;
  front.fy = 611.75;
  front.cx = 319.5;
  front.cy = 241.125;
  front.distortion = {-0.2875, 0.0915, 0.00125, -0.0005, -0.0123456789};
  CameraCalibration rear;  // ideal: all zero
  {
    auto store = Open();
    ASSERT_NE(store, nullptr);
    CameraCalibration old = front;
    old.fx = 100;
    ASSERT_TRUE(store->SaveCamera("front", old).ok());
    ASSERT_TRUE(store->SaveCamera("front", front).ok());
    ASSERT_TRUE(store->SaveCamera("rear", rear).ok());
  }
  auto store = Open();
  ASSERT_NE(store, nullptr);
  StatusOr<std::vector<CameraRecord>> cameras = store->LoadCameras();
  ASSERT_TRUE(cameras.ok()) << cameras.status().ToString();
  ASSERT_EQ(cameras->size(), 2u);
  EXPECT_EQ((*cameras)[0].camera_id, "front");
  EXPECT_TRUE(SameCalibration((*cameras)[0].calibration, front));
  EXPECT_EQ((*cameras)[1].camera_id, "rear");
  EXPECT_TRUE((*cameras)[1].calibration.IsIdeal());
}

TEST_P(ObjectStoreConformance, LastSeenWithoutWorldKeepsThePreviousEstimate) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->InsertObject(MakeObject(1, "box", 1)).ok());
  LastSeen seen;
  seen.polygon = {{0, 0}, {1, 0}, {1, 1}};
  ASSERT_TRUE(store->UpdateLastSeen(1, seen, WorldEstimate{1, 2, 3, 4}).ok());
  seen.timestamp_ns = 99;
  ASSERT_TRUE(store->UpdateLastSeen(1, seen, std::nullopt).ok());
  auto loaded = store->LoadAll();
  ASSERT_TRUE(loaded.ok());
  EXPECT_EQ((*loaded)[0].last_seen->timestamp_ns, 99);
  ASSERT_TRUE((*loaded)[0].world.has_value());
  EXPECT_EQ((*loaded)[0].world->y_m, 2);
  EXPECT_EQ(store->UpdateLastSeen(5, seen, std::nullopt).code(), StatusCode::kNotFound);
}

TEST_P(ObjectStoreConformance, LastSeenBatchIsOneCommitAndSkipsUnknownObjects) {
  {
    auto store = Open();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->InsertObject(MakeObject(1, "box", 1)).ok());
    ASSERT_TRUE(store->InsertObject(MakeObject(2, "cup", 1)).ok());
    LastSeen a, b;
    a.polygon = {{0, 0}, {1, 0}, {1, 1}};
    a.timestamp_ns = 10;
    b.polygon = {{5, 5}, {9, 5}, {9, 9}};
    b.timestamp_ns = 11;
    b.confidence = 0.5;
    std::vector<int64_t> not_found;
    ASSERT_TRUE(store
                    ->UpdateLastSeenBatch({{1, a, WorldEstimate{1, 2, 3, 4}},
                                           {42, a, std::nullopt},
                                           {2, b, std::nullopt}},
                                          &not_found)
                    .ok());
    EXPECT_EQ(not_found, std::vector<int64_t>{42});
    EXPECT_TRUE(store->UpdateLastSeenBatch({}).ok());
  }
  auto reopened = Open();  // durable: read back from the database
  ASSERT_NE(reopened, nullptr);
  auto loaded = reopened->LoadAll();
  ASSERT_TRUE(loaded.ok());
  ASSERT_EQ(loaded->size(), 2u);
  ASSERT_TRUE((*loaded)[0].last_seen.has_value());
  EXPECT_EQ((*loaded)[0].last_seen->timestamp_ns, 10);
  ASSERT_TRUE((*loaded)[0].world.has_value());
  EXPECT_EQ((*loaded)[0].world->z_m, 3);
  ASSERT_TRUE((*loaded)[1].last_seen.has_value());
  EXPECT_EQ((*loaded)[1].last_seen->timestamp_ns, 11);
  EXPECT_EQ((*loaded)[1].last_seen->confidence, 0.5);
  EXPECT_EQ((*loaded)[1].last_seen->polygon.size(), 3u);
  EXPECT_FALSE((*loaded)[1].world.has_value());
}

TEST_P(ObjectStoreConformance, DuplicateIdOrNameIsAlreadyExistsCaseInsensitively) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->InsertObject(MakeObject(1, "Box", 1)).ok());
  Status same_id = store->InsertObject(MakeObject(1, "other", 1));
  EXPECT_EQ(same_id.code(), StatusCode::kAlreadyExists);
  EXPECT_THAT(same_id.message(), HasSubstr("object 1"));
  Status same_name = store->InsertObject(MakeObject(2, "bOX", 1));
  EXPECT_EQ(same_name.code(), StatusCode::kAlreadyExists);
  EXPECT_THAT(same_name.message(), HasSubstr("'Box'"));
  // Nothing of the refused objects was written (the transaction rolled back).
  auto loaded = store->LoadAll();
  ASSERT_TRUE(loaded.ok());
  EXPECT_EQ(loaded->size(), 1u);
}

TEST_P(ObjectStoreConformance, InsertAndDeleteViewsKeepIdsIncreasing) {
  {
    auto store = Open();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->InsertObject(MakeObject(1, "box", 1)).ok());
    ASSERT_TRUE(store->InsertView(1, MakeView(2, 25, 9, true)).ok());
    ASSERT_TRUE(store->InsertView(1, MakeView(3, 25, 10, false)).ok());
    EXPECT_EQ(store->InsertView(1, MakeView(3, 25, 11, false)).code(), StatusCode::kAlreadyExists);
    EXPECT_EQ(store->InsertView(8, MakeView(1, 25, 11, false)).code(), StatusCode::kNotFound);
    ASSERT_TRUE(store->DeleteView(1, 3).ok());
    EXPECT_EQ(store->DeleteView(1, 3).code(), StatusCode::kNotFound);
  }
  auto store = Open();
  ASSERT_NE(store, nullptr);
  auto loaded = store->LoadAll();
  ASSERT_TRUE(loaded.ok());
  ASSERT_EQ((*loaded)[0].views.size(), 2u);
  EXPECT_EQ((*loaded)[0].views[0].id, 1);
  EXPECT_EQ((*loaded)[0].views[1].id, 2);
  // View 3 was deleted but its id is not handed out again.
  EXPECT_EQ((*loaded)[0].next_view_id, 4);
}

TEST_P(ObjectStoreConformance, RenameAndDelete) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->InsertObject(MakeObject(1, "box", 2)).ok());
  ASSERT_TRUE(store->InsertObject(MakeObject(2, "crate", 1)).ok());
  EXPECT_EQ(store->RenameObject(2, "BOX").code(), StatusCode::kAlreadyExists);
  EXPECT_TRUE(store->RenameObject(1, "Box").ok());  // a change of case of its own name
  EXPECT_EQ(store->RenameObject(9, "x").code(), StatusCode::kNotFound);
  LastSeen seen;
  seen.polygon = {{0, 0}, {1, 0}, {1, 1}};
  ASSERT_TRUE(store->UpdateLastSeen(1, seen, std::nullopt).ok());
  ASSERT_TRUE(store->DeleteObject(1).ok());
  EXPECT_EQ(store->DeleteObject(1).code(), StatusCode::kNotFound);
  auto loaded = store->LoadAll();
  ASSERT_TRUE(loaded.ok());
  ASSERT_EQ(loaded->size(), 1u);
  EXPECT_EQ((*loaded)[0].name, "crate");
  // The deleted object's views and last-seen row went with it.
  store.reset();
  EXPECT_EQ(backend_->QueryInt("SELECT (SELECT COUNT(*) FROM views WHERE object_id = 1) + "
                               "(SELECT COUNT(*) FROM last_seen WHERE object_id = 1)"),
            0);
}

TEST_P(ObjectStoreConformance, OtherSchemaVersionFailsClearlyAndLeavesTheDatabaseAlone) {
  {
    auto store = Open();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->InsertObject(MakeObject(1, "box", 1)).ok());
  }
  const int newer = backend_->SchemaVersion() + 1;
  backend_->Exec("UPDATE schema_version SET version = " + std::to_string(newer));
  auto store = backend_->TryOpen();
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(store.status().message(), HasSubstr("schema version " + std::to_string(newer)));
  EXPECT_THAT(store.status().message(),
              HasSubstr("reads schema version " + std::to_string(backend_->SchemaVersion())));
  EXPECT_THAT(store.status().message(), HasSubstr("newer reacq-server"));
  EXPECT_EQ(backend_->QueryInt("SELECT version FROM schema_version"), newer);
  EXPECT_EQ(backend_->QueryInt("SELECT COUNT(*) FROM objects"), 1);
}

TEST(SqliteObjectStore, ForeignDatabasesAndNonDatabasesAreRefused) {
  TempDir dir;
  const std::string other = dir.File("other.db");
  ExecRaw(other, "CREATE TABLE t (x INTEGER)");
  auto a = SqliteObjectStore::Open(other);
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(a.status().message(), HasSubstr("not a Reacq object database"));

  const std::string text = dir.File("notes.txt");
  std::ofstream(text) << "this is not a database, just some text that is long enough to have "
                         "a header of its own................................................";
  auto b = SqliteObjectStore::Open(text);
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(b.status().message(), HasSubstr("not a SQLite database"));

  SqliteStoreOptions no_create;
  no_create.create_if_missing = false;
  auto c = SqliteObjectStore::Open(dir.File("missing.db"), no_create);
  EXPECT_EQ(c.status().code(), StatusCode::kNotFound);
  EXPECT_FALSE(std::filesystem::exists(dir.File("missing.db")));
}

TEST_P(ObjectStoreConformance, CorruptBlobIsDataLossNamingTheView) {
  {
    auto store = Open();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->InsertObject(MakeObject(4, "box", 2)).ok());
  }
  backend_->Exec(backend_->CorruptViewSql(4, 2));
  auto store = Open();
  ASSERT_NE(store, nullptr);
  auto loaded = store->LoadAll();
  ASSERT_FALSE(loaded.ok());
  EXPECT_EQ(loaded.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(loaded.status().message(), HasSubstr("object 4 view 2"));
}

TEST(SqliteObjectStore, SecondOpenOfTheSameFileIsUnavailable) {
  TempDir dir;
  const std::string path = dir.File("objects.db");
  auto first = OpenOrDie(path);
  auto second = SqliteObjectStore::Open(path);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), StatusCode::kUnavailable);
  EXPECT_THAT(second.status().message(), HasSubstr("in use by another process"));
  EXPECT_THAT(second.status().message(), HasSubstr("pid " + std::to_string(getpid())));
  first.reset();
  EXPECT_NE(OpenOrDie(path), nullptr);  // released on close
}

TEST_P(ObjectStoreConformance, AcknowledgedWritesSurviveAKilledProcess) {
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    auto store = backend_->TryOpen();
    if (!store.ok()) _exit(1);
    for (int i = 1; i <= 5; ++i) {
      if (!(*store)->InsertObject(MakeObject(i, "object " + std::to_string(i), 2)).ok()) _exit(2);
    }
    if (!(*store)->InsertView(1, MakeView(3, 40, 77, true)).ok()) _exit(3);
    // Die without closing: no checkpoint, no destructor (SQLite: the WAL holds everything).
    kill(getpid(), SIGKILL);
    _exit(4);
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status)) << "child exited with " << WEXITSTATUS(status);
  EXPECT_EQ(WTERMSIG(status), SIGKILL);
  auto store = Open();
  ASSERT_NE(store, nullptr);
  auto loaded = store->LoadAll();
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  ASSERT_EQ(loaded->size(), 5u);
  EXPECT_EQ((*loaded)[0].views.size(), 3u);
  EXPECT_EQ((*loaded)[4].name, "object 5");
}

std::vector<int64_t> StoredViewIds(SqliteObjectStore* store, int64_t object_id) {
  std::vector<int64_t> ids;
  auto loaded = store->LoadAll();
  EXPECT_TRUE(loaded.ok()) << loaded.status().ToString();
  if (!loaded.ok()) return ids;
  for (const Object& o : *loaded) {
    if (o.id != object_id) continue;
    for (const View& v : o.views) ids.push_back(v.id);
  }
  return ids;
}

// Issue 12: a replacement was InsertView then DeleteView, two transactions; a crash or a failed
// delete between them left max_views + 1 views.
TEST(SqliteObjectStore, ReplaceViewIsOneTransaction) {
  TempDir dir;
  auto store = OpenOrDie(dir.File("objects.db"));
  ASSERT_TRUE(store->InsertObject(MakeObject(1, "box", 2)).ok());
  // The delete half fails (no view 9): the insert half is rolled back with it.
  Status missing = store->ReplaceView(1, MakeView(3, 40, 5, false), 9);
  EXPECT_EQ(missing.code(), StatusCode::kNotFound) << missing.ToString();
  EXPECT_EQ(StoredViewIds(store.get(), 1), (std::vector<int64_t>{1, 2}));
  // The insert half fails (view 2 exists): nothing is deleted.
  Status duplicate = store->ReplaceView(1, MakeView(2, 40, 5, false), 1);
  EXPECT_EQ(duplicate.code(), StatusCode::kAlreadyExists) << duplicate.ToString();
  EXPECT_EQ(StoredViewIds(store.get(), 1), (std::vector<int64_t>{1, 2}));
  ASSERT_TRUE(store->ReplaceView(1, MakeView(3, 40, 5, false), 2).ok());
  EXPECT_EQ(StoredViewIds(store.get(), 1), (std::vector<int64_t>{1, 3}));
  EXPECT_EQ(store->ReplaceView(7, MakeView(4, 40, 5, false), 1).code(), StatusCode::kNotFound);
}

// Issue 12: the kill -9 tests cannot tell synchronous=FULL from OFF (SIGKILL keeps the page
// cache), so the settings that make an acknowledged write survive a power loss are asserted.
TEST(SqliteObjectStore, DurabilityIsWalWithSynchronousFull) {
  TempDir dir;
  auto store = OpenOrDie(dir.File("objects.db"));
  EXPECT_EQ(*store->JournalMode(), "wal");
  EXPECT_EQ(*store->Pragma("synchronous"), "2");  // 0 OFF, 1 NORMAL, 2 FULL, 3 EXTRA
  EXPECT_EQ(*store->Pragma("foreign_keys"), "1");
  store.reset();
  auto reopened = OpenOrDie(dir.File("objects.db"));  // per connection: set again on open
  EXPECT_EQ(*reopened->Pragma("synchronous"), "2");
  EXPECT_EQ(*reopened->JournalMode(), "wal");
}

// Issue 12: the next id on load was max(id) + 1, so deleting the newest object and restarting
// handed its id to the next new object while a planner or tablet may still hold the old one.
TEST(SqliteObjectStore, ObjectIdsAreNeverReusedAcrossARestart) {
  TempDir dir;
  const std::string path = dir.File("objects.db");
  {
    auto store = OpenOrDie(path);
    EXPECT_EQ(*store->NextObjectId(), 1);
    ASSERT_TRUE(store->InsertObject(MakeObject(1, "box", 1)).ok());
    ASSERT_TRUE(store->InsertObject(MakeObject(2, "cup", 1)).ok());
    ASSERT_TRUE(store->DeleteObject(2).ok());
    EXPECT_EQ(*store->NextObjectId(), 3);
  }
  auto store = OpenOrDie(path);
  EXPECT_EQ(*store->NextObjectId(), 3);
  Status reused = store->InsertObject(MakeObject(2, "other cup", 1));
  EXPECT_EQ(reused.code(), StatusCode::kAlreadyExists);
  EXPECT_THAT(reused.message(), HasSubstr("never reused"));
  // Through the engine: a restarted engine gives the next object id 3, not 2.
  StatusOr<std::unique_ptr<Reacquirer>> engine =
      Reacquirer::Create(EngineOptions::Defaults(), store.get());
  ASSERT_TRUE(engine.ok()) << engine.status().ToString();
  Frame frame;
  frame.image = testing::LoadSample("box.png");
  StatusOr<TeachResult> taught = (*engine)->Teach(frame, testing::BoxGesture(), "new box");
  ASSERT_TRUE(taught.ok()) << taught.status().ToString();
  EXPECT_EQ(taught->object_id, 3);
}

// A schema-1 file written before the counter existed gets it, from its largest id.
TEST(SqliteObjectStore, TheIdCounterIsAddedToOlderFiles) {
  TempDir dir;
  const std::string path = dir.File("objects.db");
  {
    auto store = OpenOrDie(path);
    ASSERT_TRUE(store->InsertObject(MakeObject(4, "box", 1)).ok());
  }
  ExecRaw(path, "DROP TABLE object_id_counter");
  auto store = OpenOrDie(path);
  EXPECT_EQ(*store->NextObjectId(), 5);
}

// ---- schema 1 -> 2 ---------------------------------------------------------------------------

// tests/server/data/schema1-objects.db was written by the schema-1 store (main at 711559f):
// "tire pallet" (3 views, last seen, world estimate), "Red Crate" (2 views) and "box" (taught
// through the engine from box.png, 655 SIFT keypoints), object 2 deleted. Next to it,
// schema1-objects.expected holds what that store's LoadAll returned from it, each object
// SerializeObject'ed behind a uint32 length.
const std::string kSchema1Fixture =
    std::string(REACQ_SOURCE_DIR) + "/tests/server/data/schema1-objects.db";

std::vector<std::string> ExpectedSchema1Objects() {
  std::ifstream in(std::string(REACQ_SOURCE_DIR) + "/tests/server/data/schema1-objects.expected",
                   std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::vector<std::string> objects;
  for (size_t at = 0; at + 4 <= bytes.size();) {
    uint32_t n;
    std::memcpy(&n, bytes.data() + at, 4);
    objects.push_back(bytes.substr(at + 4, n));
    at += 4 + n;
  }
  return objects;
}

int64_t QueryIntRaw(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  int64_t v = -1;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr) == SQLITE_OK &&
      sqlite3_step(stmt) == SQLITE_ROW) {
    v = sqlite3_column_int64(stmt, 0);
  }
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return v;
}

TEST(SqliteObjectStore, ASchemaOneFileIsMigratedAndLoadsIdentically) {
  TempDir dir;
  const std::string path = dir.File("objects.db");
  std::filesystem::copy_file(kSchema1Fixture, path);
  ASSERT_EQ(QueryIntRaw(path, "SELECT version FROM schema_version"), 1);
  const std::vector<std::string> expected = ExpectedSchema1Objects();
  ASSERT_EQ(expected.size(), 3u);
  {
    auto store = OpenOrDie(path);
    ASSERT_NE(store, nullptr);
    auto loaded = store->LoadAll();
    ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
    ASSERT_EQ(loaded->size(), expected.size());
    for (size_t i = 0; i < expected.size(); ++i) {
      EXPECT_TRUE(SerializeObject((*loaded)[i]) == expected[i])
          << "object " << (*loaded)[i].id << " '" << (*loaded)[i].name
          << "' loads differently after the migration";
    }
    EXPECT_EQ(*store->NextObjectId(), 5);  // deleted object 2's id stays used
    // It is a schema-2 store now: views are written and read in the new table.
    ASSERT_TRUE(store->InsertView(1, MakeView(4, 12, 9, true)).ok());
  }
  EXPECT_EQ(QueryIntRaw(path, "SELECT version FROM schema_version"), 2);
  EXPECT_EQ(QueryIntRaw(path, "SELECT COUNT(*) FROM views"), 7);
  EXPECT_EQ(QueryIntRaw(path, "SELECT COUNT(*) FROM pragma_table_info('views')"), 4);
  // The backup is the schema-1 file as it was.
  const std::string backup = path + ".schema1.bak";
  ASSERT_TRUE(std::filesystem::exists(backup));
  EXPECT_EQ(QueryIntRaw(backup, "SELECT version FROM schema_version"), 1);
  EXPECT_EQ(QueryIntRaw(backup, "SELECT SUM(num_keypoints) FROM views"), 37 + 44 + 51 + 37 + 44 + 655);
  // Opened again: nothing more to migrate, no second backup.
  {
    auto store = OpenOrDie(path);
    ASSERT_NE(store, nullptr);
    auto loaded = store->LoadAll();
    ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
    EXPECT_EQ((*loaded)[0].views.size(), 4u);
  }
  EXPECT_FALSE(std::filesystem::exists(path + ".schema1.2.bak"));
}

// A schema-1 view that cannot be read refuses the migration, naming it, and the file stays at
// schema 1 with its old views table. (What a crash in the middle leaves is SQLite's
// transaction guarantee, which this test does not exercise.)
TEST(SqliteObjectStore, AFailedMigrationLeavesTheFileAtSchemaOne) {
  TempDir dir;
  const std::string path = dir.File("objects.db");
  std::filesystem::copy_file(kSchema1Fixture, path);
  ExecRaw(path, "UPDATE views SET descriptors = x'0102' WHERE object_id = 3 AND view_id = 2");
  auto store = SqliteObjectStore::Open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(store.status().message(), HasSubstr("object 3 view 2"));
  EXPECT_THAT(store.status().message(), HasSubstr("left at schema 1"));
  EXPECT_EQ(QueryIntRaw(path, "SELECT version FROM schema_version"), 1);
  EXPECT_EQ(QueryIntRaw(path, "SELECT COUNT(*) FROM views"), 6);
  EXPECT_EQ(QueryIntRaw(path, "SELECT SUM(num_keypoints) FROM views"), 37 + 44 + 51 + 37 + 44 + 655);
  EXPECT_EQ(QueryIntRaw(path, "SELECT COUNT(*) FROM sqlite_master WHERE name = 'views_v2'"), 0);
}

TEST(DefaultDatabasePath, FollowsXdgThenHome) {
  const char* old_xdg = std::getenv("XDG_DATA_HOME");
  const char* old_home = std::getenv("HOME");
  const std::string saved_xdg = old_xdg ? old_xdg : "";
  const std::string saved_home = old_home ? old_home : "";
  setenv("XDG_DATA_HOME", "/data/xdg", 1);
  setenv("HOME", "/home/robot", 1);
  EXPECT_EQ(DefaultDatabasePath(), "/data/xdg/reacq/objects.db");
  unsetenv("XDG_DATA_HOME");
  EXPECT_EQ(DefaultDatabasePath(), "/home/robot/.local/share/reacq/objects.db");
  setenv("XDG_DATA_HOME", "relative/is/ignored", 1);
  EXPECT_EQ(DefaultDatabasePath(), "/home/robot/.local/share/reacq/objects.db");
  if (old_xdg) {
    setenv("XDG_DATA_HOME", saved_xdg.c_str(), 1);
  } else {
    unsetenv("XDG_DATA_HOME");
  }
  if (old_home) setenv("HOME", saved_home.c_str(), 1);
}

}  // namespace
}  // namespace reacq
