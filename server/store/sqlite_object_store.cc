#include "server/store/sqlite_object_store.h"

#include "server/store/point_blob.h"
#include "server/store/view_blob.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <utility>

namespace reacq {
namespace {

// 'RQDB': marks the file as a Reacq object database (PRAGMA application_id).
constexpr int32_t kApplicationId = 0x52514442;

constexpr const char* kCreateSchema = R"sql(
CREATE TABLE schema_version (
  version INTEGER NOT NULL
);
CREATE TABLE objects (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL UNIQUE COLLATE NOCASE,  -- unique case-insensitively, like the engine
  created_ns INTEGER NOT NULL,
  next_view_id INTEGER NOT NULL,             -- view ids are never reused
  world_x_m REAL,                            -- world estimate; all NULL = unknown
  world_y_m REAL,
  world_z_m REAL,
  world_heading_rad REAL
);
CREATE TABLE views (
  object_id INTEGER NOT NULL REFERENCES objects(id) ON DELETE CASCADE,
  view_id INTEGER NOT NULL,
  from_user INTEGER NOT NULL,
  data BLOB NOT NULL,                        -- core/model SerializeView ("RQVW", versioned)
  PRIMARY KEY (object_id, view_id)
);
CREATE TABLE last_seen (
  object_id INTEGER PRIMARY KEY REFERENCES objects(id) ON DELETE CASCADE,
  timestamp_ns INTEGER NOT NULL,
  camera_id TEXT NOT NULL,
  polygon BLOB NOT NULL,                     -- float64 LE x,y pairs, px
  confidence REAL NOT NULL,
  view_id INTEGER NOT NULL,
  pose_x_m REAL,
  pose_y_m REAL,
  pose_z_m REAL,
  pose_roll_rad REAL,
  pose_pitch_rad REAL,
  pose_yaw_rad REAL
);
)sql";

// Camera calibrations (RegisterCamera), added in place like the id counter: a server that
// predates the table ignores it.
constexpr const char* kCreateCameras = R"sql(
CREATE TABLE IF NOT EXISTS cameras (
  camera_id TEXT PRIMARY KEY,
  fx REAL NOT NULL, fy REAL NOT NULL, cx REAL NOT NULL, cy REAL NOT NULL,  -- px; all 0 = ideal
  k1 REAL NOT NULL, k2 REAL NOT NULL, p1 REAL NOT NULL, p2 REAL NOT NULL, k3 REAL NOT NULL
);
)sql";

constexpr const char* kCreateCounter = R"sql(
CREATE TABLE IF NOT EXISTS object_id_counter (
  next_object_id INTEGER NOT NULL            -- one row; ids below it were handed out
);
INSERT INTO object_id_counter (next_object_id)
  SELECT COALESCE(MAX(id), 0) + 1 FROM objects
  WHERE NOT EXISTS (SELECT 1 FROM object_id_counter);
)sql";

// ---- errors ----------------------------------------------------------------------------------

Status FromSqlite(sqlite3* db, int rc, const std::string& what) {
  const int primary = rc & 0xff;
  std::string message = what + ": " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
  switch (primary) {
    case SQLITE_CONSTRAINT:
      if (rc == SQLITE_CONSTRAINT_FOREIGNKEY) return NotFound(message);
      return AlreadyExists(message);
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_CANTOPEN:
    case SQLITE_IOERR:
    case SQLITE_READONLY:
    case SQLITE_PERM:
      return Unavailable(message);
    case SQLITE_FULL:
      return ResourceExhausted(message);
    case SQLITE_CORRUPT:
      return DataLoss(message);
    case SQLITE_NOTADB:
      return FailedPrecondition(message + " (not a SQLite database)");
    default:
      return Internal(message);
  }
}

// ---- statements ------------------------------------------------------------------------------

class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) : db_(db) {
    rc_ = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr);
  }
  ~Stmt() { sqlite3_finalize(stmt_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;

  Status Prepared(const std::string& what) const {
    return rc_ == SQLITE_OK ? Status::Ok() : FromSqlite(db_, rc_, what);
  }
  void Bind(int i, int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
  void Bind(int i, double v) { sqlite3_bind_double(stmt_, i, v); }
  void Bind(int i, const std::string& v) {
    sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  void BindBlob(int i, const std::string& v) {
    sqlite3_bind_blob(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  void BindNull(int i) { sqlite3_bind_null(stmt_, i); }
  void BindOptional(int i, const std::optional<double>& v) {
    if (v) {
      Bind(i, *v);
    } else {
      BindNull(i);
    }
  }

  // SQLITE_ROW or SQLITE_DONE, or an error code.
  int Step() { return sqlite3_step(stmt_); }
  Status Run(const std::string& what) {
    const int rc = Step();
    return rc == SQLITE_DONE || rc == SQLITE_ROW ? Status::Ok() : FromSqlite(db_, rc, what);
  }

  int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  double Double(int col) const { return sqlite3_column_double(stmt_, col); }
  bool IsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  std::string Text(int col) const {
    const unsigned char* p = sqlite3_column_text(stmt_, col);
    return p ? std::string(reinterpret_cast<const char*>(p),
                           static_cast<size_t>(sqlite3_column_bytes(stmt_, col)))
             : std::string();
  }
  std::string Blob(int col) const {
    const void* p = sqlite3_column_blob(stmt_, col);
    const int n = sqlite3_column_bytes(stmt_, col);
    return p ? std::string(static_cast<const char*>(p), static_cast<size_t>(n)) : std::string();
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  int rc_ = SQLITE_OK;
};

Status Exec(sqlite3* db, const char* sql, const std::string& what) {
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql, nullptr, nullptr, &error);
  if (rc == SQLITE_OK) return Status::Ok();
  Status s = FromSqlite(db, rc, what);
  sqlite3_free(error);
  return s;
}

// BEGIN IMMEDIATE ... COMMIT; rolls back unless committed.
class Transaction {
 public:
  explicit Transaction(sqlite3* db) : db_(db) {}
  ~Transaction() {
    if (active_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  Status Begin(bool write = true) {
    Status s = Exec(db_, write ? "BEGIN IMMEDIATE" : "BEGIN", "begin transaction");
    active_ = s.ok();
    return s;
  }
  Status Commit() {
    Status s = Exec(db_, "COMMIT", "commit");
    if (s.ok()) active_ = false;
    return s;
  }

 private:
  sqlite3* db_;
  bool active_ = false;
};

// ---- blobs: little-endian float64 ------------------------------------------------------------

using point_blob::DecodePoints;
using point_blob::EncodePoints;
using point_blob::GetF64;
using point_blob::PutF64;

StatusOr<Homography> DecodeHomography(const std::string& blob, const std::string& what) {
  if (blob.size() != 72) {
    return DataLoss(what + ": homography blob has " + std::to_string(blob.size()) +
                    " bytes, expected 72");
  }
  Homography h;
  for (int i = 0; i < 9; ++i) h(i / 3, i % 3) = GetF64(blob.data() + 8 * i);
  return h;
}

// ---- optional pose columns -------------------------------------------------------------------

void BindPose(Stmt& stmt, int first, const std::optional<Pose6D>& pose) {
  if (!pose) {
    for (int i = 0; i < 6; ++i) stmt.BindNull(first + i);
    return;
  }
  stmt.Bind(first + 0, pose->x_m);
  stmt.Bind(first + 1, pose->y_m);
  stmt.Bind(first + 2, pose->z_m);
  stmt.Bind(first + 3, pose->roll_rad);
  stmt.Bind(first + 4, pose->pitch_rad);
  stmt.Bind(first + 5, pose->yaw_rad);
}

StatusOr<std::optional<Pose6D>> ReadPose(const Stmt& stmt, int first, const std::string& what) {
  int nulls = 0;
  for (int i = 0; i < 6; ++i) nulls += stmt.IsNull(first + i) ? 1 : 0;
  if (nulls == 6) return std::optional<Pose6D>();
  if (nulls != 0) return DataLoss(what + ": pose columns are partly NULL");
  Pose6D p;
  p.x_m = stmt.Double(first + 0);
  p.y_m = stmt.Double(first + 1);
  p.z_m = stmt.Double(first + 2);
  p.roll_rad = stmt.Double(first + 3);
  p.pitch_rad = stmt.Double(first + 4);
  p.yaw_rad = stmt.Double(first + 5);
  return std::optional<Pose6D>(p);
}

std::string ObjectLabel(int64_t id) { return "object " + std::to_string(id); }

// ---- schema 1 -> 2 ---------------------------------------------------------------------------

// Schema 1 (reacq-server up to 2026-12) stored a view as 23 columns of its own format; schema 2
// stores SerializeView's blob, the PostgreSQL store's format. This reader of the old columns is
// schema 1's LoadAll, kept for the migration only.
constexpr const char* kSelectSchema1Views =
    "SELECT object_id, view_id, timestamp_ns, camera_id, from_user, image_width, image_height, "
    "scale_to_teach, pose_x_m, pose_y_m, pose_z_m, pose_roll_rad, pose_pitch_rad, pose_yaw_rad, "
    "gesture, teach_gesture_undistorted, teach_from_view, num_keypoints, points, "
    "points_undistorted, descriptor_type, descriptor_cols, descriptors FROM views "
    "ORDER BY object_id, view_id";

StatusOr<View> ReadSchema1View(const Stmt& stmt, const std::string& what) {
  View v;
  v.id = stmt.Int(1);
  v.timestamp_ns = stmt.Int(2);
  v.camera_id = stmt.Text(3);
  v.from_user = stmt.Int(4) != 0;
  v.image_width = static_cast<int>(stmt.Int(5));
  v.image_height = static_cast<int>(stmt.Int(6));
  v.scale_to_teach = stmt.Double(7);
  StatusOr<std::optional<Pose6D>> pose = ReadPose(stmt, 8, what);
  if (!pose.ok()) return pose.status();
  v.robot_pose = *pose;
  StatusOr<std::vector<cv::Point2d>> gesture = DecodePoints(stmt.Blob(14), what + " gesture");
  if (!gesture.ok()) return gesture.status();
  v.gesture = std::move(*gesture);
  StatusOr<std::vector<cv::Point2d>> teach =
      DecodePoints(stmt.Blob(15), what + " teach_gesture_undistorted");
  if (!teach.ok()) return teach.status();
  v.teach_gesture_undistorted = std::move(*teach);
  StatusOr<Homography> h = DecodeHomography(stmt.Blob(16), what + " teach_from_view");
  if (!h.ok()) return h.status();
  v.teach_from_view = *h;
  const int64_t n = stmt.Int(17);
  StatusOr<std::vector<cv::Point2d>> points = DecodePoints(stmt.Blob(18), what + " points");
  if (!points.ok()) return points.status();
  StatusOr<std::vector<cv::Point2d>> undistorted =
      DecodePoints(stmt.Blob(19), what + " points_undistorted");
  if (!undistorted.ok()) return undistorted.status();
  if (static_cast<int64_t>(points->size()) != n ||
      static_cast<int64_t>(undistorted->size()) != n) {
    return DataLoss(what + ": " + std::to_string(n) + " keypoints but " +
                    std::to_string(points->size()) + " points and " +
                    std::to_string(undistorted->size()) + " undistorted points");
  }
  v.points = std::move(*points);
  v.points_undistorted = std::move(*undistorted);
  const int type = static_cast<int>(stmt.Int(20));
  const int64_t cols = stmt.Int(21);
  const std::string descriptors = stmt.Blob(22);
  if (type < 0 || type > CV_64FC4 || cols < 0) return DataLoss(what + ": bad descriptor type/size");
  const int64_t row_bytes = cols * static_cast<int64_t>(CV_ELEM_SIZE(type));
  if (static_cast<int64_t>(descriptors.size()) != n * row_bytes) {
    return DataLoss(what + ": descriptor blob has " + std::to_string(descriptors.size()) +
                    " bytes, expected " + std::to_string(n * row_bytes));
  }
  if (n > 0 && cols > 0) {
    v.descriptors.create(static_cast<int>(n), static_cast<int>(cols), type);
    std::memcpy(v.descriptors.data, descriptors.data(), descriptors.size());
  } else {
    v.descriptors = cv::Mat(0, static_cast<int>(cols), type);
  }
  return v;
}

// Rewrites every schema-1 view row as a schema-2 row and stamps version 2, inside the caller's
// transaction: on any error nothing is changed. Views that schema 2 cannot hold (descriptors
// other than 128 bytes, which no reacq-server wrote) refuse the migration, naming the view.
Status MigrateSchema1To2(sqlite3* db, const std::string& where, int64_t* num_views) {
  *num_views = 0;
  REACQ_RETURN_IF_ERROR(Exec(db,
                             "CREATE TABLE views_v2 ("
                             "  object_id INTEGER NOT NULL REFERENCES objects(id) ON DELETE CASCADE,"
                             "  view_id INTEGER NOT NULL,"
                             "  from_user INTEGER NOT NULL,"
                             "  data BLOB NOT NULL,"
                             "  PRIMARY KEY (object_id, view_id))",
                             where + ": migrate: create the schema-2 views table"));
  Stmt select(db, kSelectSchema1Views);
  REACQ_RETURN_IF_ERROR(select.Prepared(where + ": migrate: read schema-1 views"));
  int rc;
  while ((rc = select.Step()) == SQLITE_ROW) {
    const std::string what = where + ": migrate " + ObjectLabel(select.Int(0)) + " view " +
                             std::to_string(select.Int(1));
    StatusOr<View> view = ReadSchema1View(select, what);
    if (!view.ok()) return view.status();
    Status storable = view_blob::CheckStorable(what, *view);
    if (!storable.ok()) return FailedPrecondition(storable.message());
    Stmt insert(db,
                "INSERT INTO views_v2 (object_id, view_id, from_user, data) VALUES (?1, ?2, ?3, ?4)");
    REACQ_RETURN_IF_ERROR(insert.Prepared(what));
    insert.Bind(1, select.Int(0));
    insert.Bind(2, view->id);
    insert.Bind(3, static_cast<int64_t>(view->from_user ? 1 : 0));
    insert.BindBlob(4, SerializeView(*view));
    Status inserted = insert.Run(what);
    if (!inserted.ok()) return DataLoss(inserted.message() + " (a view of no object?)");
    ++*num_views;
  }
  if (rc != SQLITE_DONE) return FromSqlite(db, rc, where + ": migrate: read schema-1 views");
  return Exec(db,
              "DROP TABLE views; ALTER TABLE views_v2 RENAME TO views; "
              "UPDATE schema_version SET version = 2;",
              where + ": migrate: replace the views table");
}

// ---- the process lock ------------------------------------------------------------------------

StatusOr<int> TakeProcessLock(const std::string& db_path) {
  const std::string lock_path = db_path + ".lock";
  const int fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) {
    return Unavailable("cannot open lock file " + lock_path + ": " + std::strerror(errno));
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    std::string holder;
    char buffer[64] = {};
    if (::pread(fd, buffer, sizeof buffer - 1, 0) > 0) holder = buffer;
    while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
    ::close(fd);
    if (err == EWOULDBLOCK) {
      return Unavailable("database " + db_path + " is in use by another process" +
                         (holder.empty() ? "" : " (pid " + holder + ")") + ": lock file " +
                         lock_path + " is held. Is another reacq-server running on it?");
    }
    return Unavailable("cannot lock " + lock_path + ": " + std::strerror(err));
  }
  // Record the holder, for the message above.
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, pid.data(), pid.size(), 0) < 0) {
    // Diagnostics only; the lock itself is held.
  }
  return fd;
}

}  // namespace

std::string DefaultDatabasePath() {
  const char* xdg = std::getenv("XDG_DATA_HOME");
  if (xdg != nullptr && xdg[0] == '/') return std::string(xdg) + "/reacq/objects.db";
  const char* home = std::getenv("HOME");
  if (home != nullptr && home[0] != '\0')
    return std::string(home) + "/.local/share/reacq/objects.db";
  return "reacq-objects.db";
}

SqliteObjectStore::SqliteObjectStore(std::string path, sqlite3* db, int lock_fd)
    : path_(std::move(path)), db_(db), lock_fd_(lock_fd) {}

SqliteObjectStore::~SqliteObjectStore() {
  // Closing checkpoints the WAL into the main file (and removes it) when this is the last
  // connection; the lock is released only after SQLite has closed its file descriptors.
  sqlite3_close_v2(db_);
  if (lock_fd_ >= 0) ::close(lock_fd_);
}

StatusOr<std::unique_ptr<SqliteObjectStore>> SqliteObjectStore::Open(
    const std::string& path, const SqliteStoreOptions& options) {
  if (path.empty()) return InvalidArgument("database path is empty");
  std::error_code ec;
  const bool exists = std::filesystem::exists(path, ec);
  if (!exists) {
    if (!options.create_if_missing) return NotFound("database " + path + " does not exist");
    const std::filesystem::path parent = std::filesystem::path(path).parent_path();
    if (!parent.empty()) {
      std::filesystem::create_directories(parent, ec);
      if (ec) {
        return Unavailable("cannot create the directory " + parent.string() + " of database " +
                           path + ": " + ec.message());
      }
    }
  } else if (std::filesystem::is_directory(path, ec)) {
    return FailedPrecondition("database path " + path + " is a directory");
  }

  int lock_fd = -1;
  if (options.exclusive_process_lock) {
    StatusOr<int> fd = TakeProcessLock(path);
    if (!fd.ok()) return fd.status();
    lock_fd = *fd;
  }
  sqlite3* db = nullptr;
  const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX |
                    (options.create_if_missing ? SQLITE_OPEN_CREATE : 0);
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    Status s = FromSqlite(db, rc, "cannot open database " + path);
    sqlite3_close_v2(db);
    if (lock_fd >= 0) ::close(lock_fd);
    return s;
  }
  std::unique_ptr<SqliteObjectStore> store(new SqliteObjectStore(path, db, lock_fd));
  sqlite3_busy_timeout(db, options.busy_timeout_ms);
  sqlite3_extended_result_codes(db, 1);
  REACQ_RETURN_IF_ERROR(store->InitSchema(options.create_if_missing));
  REACQ_RETURN_IF_ERROR(
      Exec(db, options.synchronous_full ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL",
           "database " + path + ": set synchronous"));
  return store;
}

Status SqliteObjectStore::InitSchema(bool create_if_missing) {
  const std::string where = "database " + path_;
  // Read what is there before changing anything: a file of another version or another
  // application is refused untouched.
  bool has_version_table = false;
  bool migrate_from_1 = false;
  int num_tables = 0;
  {
    Stmt stmt(db_, "SELECT name FROM sqlite_master WHERE type = 'table'");
    REACQ_RETURN_IF_ERROR(stmt.Prepared(where));
    int rc;
    while ((rc = stmt.Step()) == SQLITE_ROW) {
      ++num_tables;
      if (stmt.Text(0) == "schema_version") has_version_table = true;
    }
    if (rc != SQLITE_DONE) return FromSqlite(db_, rc, where);
  }
  int64_t application_id = 0;
  {
    Stmt stmt(db_, "PRAGMA application_id");
    REACQ_RETURN_IF_ERROR(stmt.Prepared(where));
    if (stmt.Step() == SQLITE_ROW) application_id = stmt.Int(0);
  }
  if (application_id != 0 && application_id != kApplicationId) {
    return FailedPrecondition(where + " is not a Reacq object database (application_id " +
                              std::to_string(application_id) + ")");
  }
  if (num_tables > 0) {
    if (!has_version_table) {
      return FailedPrecondition(where +
                                " is not a Reacq object database (it has tables but no "
                                "schema_version table)");
    }
    Stmt stmt(db_, "SELECT version FROM schema_version");
    REACQ_RETURN_IF_ERROR(stmt.Prepared(where));
    if (stmt.Step() != SQLITE_ROW) {
      return DataLoss(where + ": the schema_version table is empty");
    }
    const int64_t version = stmt.Int(0);
    if (version == 1) {
      migrate_from_1 = true;
    } else if (version != kSchemaVersion) {
      return FailedPrecondition(
          where + " has schema version " + std::to_string(version) +
          "; this reacq-server reads schema version " + std::to_string(kSchemaVersion) +
          (version > kSchemaVersion ? " (the file was written by a newer reacq-server: upgrade "
                                      "this one, or point --db at another file)"
                                    : " (the file is from an older reacq-server and there is "
                                      "no migration for it)"));
    }
  } else if (!create_if_missing) {
    return FailedPrecondition(where + " is empty (no Reacq schema)");
  }

  {
    Stmt stmt(db_, "PRAGMA journal_mode=WAL");
    REACQ_RETURN_IF_ERROR(stmt.Prepared(where + ": set WAL mode"));
    if (stmt.Step() != SQLITE_ROW || stmt.Text(0) != "wal") {
      return Unavailable(where + ": cannot switch to WAL journal mode (" + stmt.Text(0) +
                         "); is the file on a network filesystem?");
    }
  }
  REACQ_RETURN_IF_ERROR(Exec(db_, "PRAGMA foreign_keys=ON", where + ": enable foreign keys"));
  if (num_tables == 0) {
    Transaction tx(db_);
    REACQ_RETURN_IF_ERROR(tx.Begin());
    REACQ_RETURN_IF_ERROR(Exec(db_, kCreateSchema, where + ": create schema"));
    const std::string stamp = "INSERT INTO schema_version (version) VALUES (" +
                              std::to_string(kSchemaVersion) +
                              "); PRAGMA application_id=" + std::to_string(kApplicationId) + ";";
    REACQ_RETURN_IF_ERROR(Exec(db_, stamp.c_str(), where + ": stamp schema version"));
    REACQ_RETURN_IF_ERROR(tx.Commit());
  }
  if (migrate_from_1) REACQ_RETURN_IF_ERROR(MigrateFromSchema1());
  // Object ids are never reused, even after the newest object is deleted: the next id is kept
  // here (added in place to schema 1 files, initialised from their largest id; a server that
  // predates it ignores the table and InsertObject catches up with the ids it wrote).
  REACQ_RETURN_IF_ERROR(Exec(db_, kCreateCounter, where + ": create the id counter"));
  REACQ_RETURN_IF_ERROR(Exec(db_, kCreateCameras, where + ": create the cameras table"));
  return Status::Ok();
}

Status SqliteObjectStore::MigrateFromSchema1() {
  const std::string where = "database " + path_;
  // A copy of the schema-1 file first, for going back to an older reacq-server.
  std::string backup = path_ + ".schema1.bak";
  std::error_code ec;
  for (int i = 2; std::filesystem::exists(backup, ec); ++i) {
    backup = path_ + ".schema1." + std::to_string(i) + ".bak";
  }
  Stmt copy(db_, "VACUUM INTO ?1");
  REACQ_RETURN_IF_ERROR(copy.Prepared(where + ": migrate: back up"));
  copy.Bind(1, backup);
  Status copied = copy.Run(where + ": migrate: back up to " + backup);
  if (!copied.ok()) {
    return Status(copied.code(), copied.message() + "; the file is left at schema 1");
  }
  int64_t num_views = 0;
  Transaction tx(db_);
  REACQ_RETURN_IF_ERROR(tx.Begin());
  Status migrated = MigrateSchema1To2(db_, where, &num_views);
  if (!migrated.ok()) {
    return Status(migrated.code(), migrated.message() + "; the file is left at schema 1");
  }
  REACQ_RETURN_IF_ERROR(tx.Commit());
  spdlog::info("store: {} migrated from schema 1 to {} ({} views); the schema-1 file is kept as {}",
               where, kSchemaVersion, num_views, backup);
  return Status::Ok();
}

StatusOr<std::string> SqliteObjectStore::JournalMode() {
  std::lock_guard<std::mutex> lock(mutex_);
  Stmt stmt(db_, "PRAGMA journal_mode");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("journal mode"));
  if (stmt.Step() != SQLITE_ROW) return Internal("PRAGMA journal_mode returned nothing");
  return stmt.Text(0);
}

StatusOr<std::vector<Object>> SqliteObjectStore::LoadAll() {
  std::lock_guard<std::mutex> lock(mutex_);
  Transaction tx(db_);
  REACQ_RETURN_IF_ERROR(tx.Begin(/*write=*/false));
  std::vector<Object> objects;
  std::map<int64_t, size_t> index;
  {
    Stmt stmt(db_,
              "SELECT id, name, created_ns, next_view_id, world_x_m, world_y_m, world_z_m, "
              "world_heading_rad FROM objects ORDER BY id");
    REACQ_RETURN_IF_ERROR(stmt.Prepared("load objects"));
    int rc;
    while ((rc = stmt.Step()) == SQLITE_ROW) {
      Object o;
      o.id = stmt.Int(0);
      o.name = stmt.Text(1);
      o.created_ns = stmt.Int(2);
      o.next_view_id = stmt.Int(3);
      if (!stmt.IsNull(4)) {
        o.world = WorldEstimate{stmt.Double(4), stmt.Double(5), stmt.Double(6), stmt.Double(7)};
      }
      index[o.id] = objects.size();
      objects.push_back(std::move(o));
    }
    if (rc != SQLITE_DONE) return FromSqlite(db_, rc, "load objects");
  }
  {
    Stmt stmt(db_, "SELECT object_id, view_id, data FROM views ORDER BY object_id, view_id");
    REACQ_RETURN_IF_ERROR(stmt.Prepared("load views"));
    int rc;
    while ((rc = stmt.Step()) == SQLITE_ROW) {
      const int64_t object_id = stmt.Int(0);
      const int64_t view_id = stmt.Int(1);
      auto it = index.find(object_id);
      const std::string what = ObjectLabel(object_id) + " view " + std::to_string(view_id);
      if (it == index.end()) return DataLoss(what + ": the object row is missing");
      StatusOr<View> view = view_blob::Decode(stmt.Blob(2), view_id, what);
      if (!view.ok()) return view.status();
      objects[it->second].views.push_back(std::move(*view));
    }
    if (rc != SQLITE_DONE) return FromSqlite(db_, rc, "load views");
  }
  {
    Stmt stmt(db_,
              "SELECT object_id, timestamp_ns, camera_id, polygon, confidence, view_id, pose_x_m, "
              "pose_y_m, pose_z_m, pose_roll_rad, pose_pitch_rad, pose_yaw_rad FROM last_seen");
    REACQ_RETURN_IF_ERROR(stmt.Prepared("load last_seen"));
    int rc;
    while ((rc = stmt.Step()) == SQLITE_ROW) {
      const int64_t object_id = stmt.Int(0);
      const std::string what = ObjectLabel(object_id) + " last_seen";
      auto it = index.find(object_id);
      if (it == index.end()) return DataLoss(what + ": the object row is missing");
      LastSeen seen;
      seen.timestamp_ns = stmt.Int(1);
      seen.camera_id = stmt.Text(2);
      StatusOr<std::vector<cv::Point2d>> polygon = DecodePoints(stmt.Blob(3), what + " polygon");
      if (!polygon.ok()) return polygon.status();
      seen.polygon = std::move(*polygon);
      seen.confidence = stmt.Double(4);
      seen.view_id = stmt.Int(5);
      StatusOr<std::optional<Pose6D>> pose = ReadPose(stmt, 6, what);
      if (!pose.ok()) return pose.status();
      seen.robot_pose = *pose;
      objects[it->second].last_seen = std::move(seen);
    }
    if (rc != SQLITE_DONE) return FromSqlite(db_, rc, "load last_seen");
  }
  for (const Object& o : objects) {
    if (o.views.empty()) return DataLoss(ObjectLabel(o.id) + " '" + o.name + "' has no views");
  }
  REACQ_RETURN_IF_ERROR(tx.Commit());
  return objects;
}

Status SqliteObjectStore::InsertViewLocked(int64_t object_id, const View& view) {
  const std::string what = ObjectLabel(object_id) + " view " + std::to_string(view.id);
  REACQ_RETURN_IF_ERROR(view_blob::CheckStorable(what, view));
  Stmt stmt(db_, "INSERT INTO views (object_id, view_id, from_user, data) VALUES (?1, ?2, ?3, ?4)");
  REACQ_RETURN_IF_ERROR(stmt.Prepared(what));
  stmt.Bind(1, object_id);
  stmt.Bind(2, view.id);
  stmt.Bind(3, static_cast<int64_t>(view.from_user ? 1 : 0));
  stmt.BindBlob(4, SerializeView(view));
  const int rc = stmt.Step();
  if (rc == SQLITE_CONSTRAINT_PRIMARYKEY || rc == SQLITE_CONSTRAINT_UNIQUE) {
    return AlreadyExists(what + " is already stored");
  }
  if (rc != SQLITE_DONE) return FromSqlite(db_, rc, "insert " + what);

  Stmt next(db_, "UPDATE objects SET next_view_id = MAX(next_view_id, ?2) WHERE id = ?1");
  REACQ_RETURN_IF_ERROR(next.Prepared(what));
  next.Bind(1, object_id);
  next.Bind(2, view.id + 1);
  return next.Run("update next_view_id of " + ObjectLabel(object_id));
}

Status SqliteObjectStore::InsertObject(const Object& object) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::string what = ObjectLabel(object.id);
  if (object.name.empty()) return InvalidArgument(what + ": empty name");
  Transaction tx(db_);
  REACQ_RETURN_IF_ERROR(tx.Begin());
  {
    Stmt stmt(db_, "SELECT id, name FROM objects WHERE id = ?1 OR name = ?2 COLLATE NOCASE");
    REACQ_RETURN_IF_ERROR(stmt.Prepared(what));
    stmt.Bind(1, object.id);
    stmt.Bind(2, object.name);
    if (stmt.Step() == SQLITE_ROW) {
      if (stmt.Int(0) == object.id) return AlreadyExists(what + " is already stored");
      return AlreadyExists("an object named '" + stmt.Text(1) + "' is already stored (id " +
                           std::to_string(stmt.Int(0)) + ")");
    }
  }
  {
    Stmt stmt(db_, "SELECT next_object_id FROM object_id_counter");
    REACQ_RETURN_IF_ERROR(stmt.Prepared(what));
    if (stmt.Step() == SQLITE_ROW && object.id < stmt.Int(0)) {
      return AlreadyExists(what + ": id " + std::to_string(object.id) +
                           " was handed out before (ids are never reused; the next is " +
                           std::to_string(stmt.Int(0)) + ")");
    }
  }
  {
    Stmt stmt(db_, "UPDATE object_id_counter SET next_object_id = MAX(next_object_id, ?1)");
    REACQ_RETURN_IF_ERROR(stmt.Prepared(what));
    stmt.Bind(1, object.id + 1);
    REACQ_RETURN_IF_ERROR(stmt.Run("advance the id counter for " + what));
  }
  int64_t next_view_id = object.next_view_id;
  for (const View& v : object.views) next_view_id = std::max(next_view_id, v.id + 1);
  {
    Stmt stmt(db_,
              "INSERT INTO objects (id, name, created_ns, next_view_id, world_x_m, world_y_m, "
              "world_z_m, world_heading_rad) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
    REACQ_RETURN_IF_ERROR(stmt.Prepared(what));
    stmt.Bind(1, object.id);
    stmt.Bind(2, object.name);
    stmt.Bind(3, object.created_ns);
    stmt.Bind(4, next_view_id);
    if (object.world) {
      stmt.Bind(5, object.world->x_m);
      stmt.Bind(6, object.world->y_m);
      stmt.Bind(7, object.world->z_m);
      stmt.Bind(8, object.world->heading_rad);
    } else {
      for (int i = 5; i <= 8; ++i) stmt.BindNull(i);
    }
    REACQ_RETURN_IF_ERROR(stmt.Run("insert " + what));
  }
  for (const View& v : object.views) REACQ_RETURN_IF_ERROR(InsertViewLocked(object.id, v));
  if (object.last_seen) {
    REACQ_RETURN_IF_ERROR(UpsertLastSeenLocked(object.id, *object.last_seen));
  }
  return tx.Commit();
}

Status SqliteObjectStore::InsertView(int64_t object_id, const View& view) {
  std::lock_guard<std::mutex> lock(mutex_);
  Transaction tx(db_);
  REACQ_RETURN_IF_ERROR(tx.Begin());
  REACQ_RETURN_IF_ERROR(CheckObjectExistsLocked(object_id));
  REACQ_RETURN_IF_ERROR(InsertViewLocked(object_id, view));
  return tx.Commit();
}

Status SqliteObjectStore::ReplaceView(int64_t object_id, const View& view,
                                      int64_t replaced_view_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  Transaction tx(db_);
  REACQ_RETURN_IF_ERROR(tx.Begin());
  REACQ_RETURN_IF_ERROR(CheckObjectExistsLocked(object_id));
  REACQ_RETURN_IF_ERROR(InsertViewLocked(object_id, view));
  REACQ_RETURN_IF_ERROR(DeleteViewLocked(object_id, replaced_view_id));
  return tx.Commit();  // both or neither
}

StatusOr<int64_t> SqliteObjectStore::NextObjectId() {
  std::lock_guard<std::mutex> lock(mutex_);
  Stmt stmt(db_, "SELECT next_object_id FROM object_id_counter");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("read the id counter"));
  if (stmt.Step() != SQLITE_ROW) return DataLoss("the object id counter is empty");
  return stmt.Int(0);
}

StatusOr<std::string> SqliteObjectStore::Pragma(const std::string& name) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::string sql = "PRAGMA " + name;
  Stmt stmt(db_, sql.c_str());
  REACQ_RETURN_IF_ERROR(stmt.Prepared(sql));
  if (stmt.Step() != SQLITE_ROW) return Internal(sql + " returned nothing");
  return stmt.Text(0);
}

Status SqliteObjectStore::DeleteView(int64_t object_id, int64_t view_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  return DeleteViewLocked(object_id, view_id);
}

Status SqliteObjectStore::DeleteViewLocked(int64_t object_id, int64_t view_id) {
  Stmt stmt(db_, "DELETE FROM views WHERE object_id = ?1 AND view_id = ?2");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("delete view"));
  stmt.Bind(1, object_id);
  stmt.Bind(2, view_id);
  REACQ_RETURN_IF_ERROR(
      stmt.Run("delete " + ObjectLabel(object_id) + " view " + std::to_string(view_id)));
  if (sqlite3_changes(db_) == 0) {
    return NotFound(ObjectLabel(object_id) + " view " + std::to_string(view_id) + " is not stored");
  }
  return Status::Ok();
}

Status SqliteObjectStore::DeleteObject(int64_t object_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  // Views and last_seen go with it (ON DELETE CASCADE), in the same implicit transaction.
  Stmt stmt(db_, "DELETE FROM objects WHERE id = ?1");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("delete object"));
  stmt.Bind(1, object_id);
  REACQ_RETURN_IF_ERROR(stmt.Run("delete " + ObjectLabel(object_id)));
  if (sqlite3_changes(db_) == 0) return NotFound(ObjectLabel(object_id) + " is not stored");
  return Status::Ok();
}

Status SqliteObjectStore::SaveCamera(const std::string& camera_id,
                                     const CameraCalibration& c) {
  std::lock_guard<std::mutex> lock(mutex_);
  Stmt stmt(db_,
            "INSERT INTO cameras (camera_id, fx, fy, cx, cy, k1, k2, p1, p2, k3) "
            "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10) ON CONFLICT (camera_id) DO UPDATE "
            "SET fx = ?2, fy = ?3, cx = ?4, cy = ?5, k1 = ?6, k2 = ?7, p1 = ?8, p2 = ?9, k3 = ?10");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("save camera"));
  stmt.Bind(1, camera_id);
  stmt.Bind(2, c.fx);
  stmt.Bind(3, c.fy);
  stmt.Bind(4, c.cx);
  stmt.Bind(5, c.cy);
  for (int k = 0; k < 5; ++k) stmt.Bind(6 + k, c.distortion[static_cast<size_t>(k)]);
  return stmt.Run("save camera '" + camera_id + "'");
}

StatusOr<std::vector<CameraRecord>> SqliteObjectStore::LoadCameras() {
  std::lock_guard<std::mutex> lock(mutex_);
  Stmt stmt(db_, "SELECT camera_id, fx, fy, cx, cy, k1, k2, p1, p2, k3 FROM cameras ORDER BY 1");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("load cameras"));
  std::vector<CameraRecord> out;
  int rc;
  while ((rc = stmt.Step()) == SQLITE_ROW) {
    CameraRecord r;
    r.camera_id = stmt.Text(0);
    r.calibration.fx = stmt.Double(1);
    r.calibration.fy = stmt.Double(2);
    r.calibration.cx = stmt.Double(3);
    r.calibration.cy = stmt.Double(4);
    for (int k = 0; k < 5; ++k) r.calibration.distortion[static_cast<size_t>(k)] = stmt.Double(5 + k);
    out.push_back(std::move(r));
  }
  if (rc != SQLITE_DONE) return FromSqlite(db_, rc, "load cameras");
  return out;
}

Status SqliteObjectStore::RenameObject(int64_t object_id, const std::string& new_name) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (new_name.empty()) return InvalidArgument(ObjectLabel(object_id) + ": empty new name");
  Transaction tx(db_);
  REACQ_RETURN_IF_ERROR(tx.Begin());
  {
    Stmt stmt(db_, "SELECT id, name FROM objects WHERE name = ?1 COLLATE NOCASE AND id != ?2");
    REACQ_RETURN_IF_ERROR(stmt.Prepared("rename"));
    stmt.Bind(1, new_name);
    stmt.Bind(2, object_id);
    if (stmt.Step() == SQLITE_ROW) {
      return AlreadyExists("an object named '" + stmt.Text(1) + "' is already stored (id " +
                           std::to_string(stmt.Int(0)) + ")");
    }
  }
  Stmt stmt(db_, "UPDATE objects SET name = ?2 WHERE id = ?1");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("rename"));
  stmt.Bind(1, object_id);
  stmt.Bind(2, new_name);
  REACQ_RETURN_IF_ERROR(stmt.Run("rename " + ObjectLabel(object_id)));
  if (sqlite3_changes(db_) == 0) return NotFound(ObjectLabel(object_id) + " is not stored");
  return tx.Commit();
}

Status SqliteObjectStore::UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                                         const std::optional<WorldEstimate>& world) {
  std::lock_guard<std::mutex> lock(mutex_);
  Transaction tx(db_);
  REACQ_RETURN_IF_ERROR(tx.Begin());
  REACQ_RETURN_IF_ERROR(CheckObjectExistsLocked(object_id));
  REACQ_RETURN_IF_ERROR(UpsertLastSeenLocked(object_id, last_seen));
  if (world) REACQ_RETURN_IF_ERROR(UpdateWorldLocked(object_id, *world));
  return tx.Commit();
}

Status SqliteObjectStore::UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                                              std::vector<int64_t>* not_found) {
  if (updates.empty()) return Status::Ok();
  std::lock_guard<std::mutex> lock(mutex_);
  Transaction tx(db_);
  REACQ_RETURN_IF_ERROR(tx.Begin());
  for (const LastSeenUpdate& u : updates) {
    Status exists = CheckObjectExistsLocked(u.object_id);
    if (exists.code() == StatusCode::kNotFound) {
      if (not_found) not_found->push_back(u.object_id);
      continue;
    }
    REACQ_RETURN_IF_ERROR(exists);
    REACQ_RETURN_IF_ERROR(UpsertLastSeenLocked(u.object_id, u.last_seen));
    if (u.world) REACQ_RETURN_IF_ERROR(UpdateWorldLocked(u.object_id, *u.world));
  }
  return tx.Commit();
}

Status SqliteObjectStore::UpdateWorldLocked(int64_t object_id, const WorldEstimate& world) {
  Stmt stmt(db_,
            "UPDATE objects SET world_x_m = ?2, world_y_m = ?3, world_z_m = ?4, "
            "world_heading_rad = ?5 WHERE id = ?1");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("update world estimate"));
  stmt.Bind(1, object_id);
  stmt.Bind(2, world.x_m);
  stmt.Bind(3, world.y_m);
  stmt.Bind(4, world.z_m);
  stmt.Bind(5, world.heading_rad);
  return stmt.Run("update world estimate of " + ObjectLabel(object_id));
}

Status SqliteObjectStore::CheckObjectExistsLocked(int64_t object_id) {
  Stmt stmt(db_, "SELECT 1 FROM objects WHERE id = ?1");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("find object"));
  stmt.Bind(1, object_id);
  const int rc = stmt.Step();
  if (rc == SQLITE_ROW) return Status::Ok();
  if (rc == SQLITE_DONE) return NotFound(ObjectLabel(object_id) + " is not stored");
  return FromSqlite(db_, rc, "find " + ObjectLabel(object_id));
}

Status SqliteObjectStore::UpsertLastSeenLocked(int64_t object_id, const LastSeen& seen) {
  Stmt stmt(db_,
            "INSERT OR REPLACE INTO last_seen (object_id, timestamp_ns, camera_id, polygon, "
            "confidence, view_id, pose_x_m, pose_y_m, pose_z_m, pose_roll_rad, pose_pitch_rad, "
            "pose_yaw_rad) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)");
  REACQ_RETURN_IF_ERROR(stmt.Prepared("last_seen"));
  stmt.Bind(1, object_id);
  stmt.Bind(2, seen.timestamp_ns);
  stmt.Bind(3, seen.camera_id);
  stmt.BindBlob(4, EncodePoints(seen.polygon));
  stmt.Bind(5, seen.confidence);
  stmt.Bind(6, seen.view_id);
  BindPose(stmt, 7, seen.robot_pose);
  return stmt.Run("store last_seen of " + ObjectLabel(object_id));
}

}  // namespace reacq
