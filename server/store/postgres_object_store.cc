#include "server/store/postgres_object_store.h"

#include "server/store/point_blob.h"
#include "server/store/view_blob.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>
#include <pqxx/pqxx>
#include <random>
#include <stdexcept>
#include <utility>

namespace reacq {
namespace {

// Serialises schema creation between servers starting at once, and orders the change log:
// every writing transaction takes it (transaction-scoped) just before it appends its change, so
// change sequence numbers are in commit order and a reader never skips one committed late.
constexpr int64_t kSchemaLockKey = 0x5251444253434831;  // "RQDBSCH1"
constexpr int64_t kChangeLockKey = 0x5251444243484731;  // "RQDBCHG1"
constexpr const char* kChannel = "reacq_changes";

constexpr const char* kCreateSchema = R"sql(
CREATE TABLE schema_version (
  version integer NOT NULL
);
CREATE SEQUENCE object_ids;
CREATE TABLE objects (
  id bigint PRIMARY KEY,
  name text NOT NULL,
  created_ns bigint NOT NULL,
  next_view_id bigint NOT NULL,          -- view ids are never reused
  world_x_m double precision,            -- world estimate; all NULL = unknown
  world_y_m double precision,
  world_z_m double precision,
  world_heading_rad double precision
);
CREATE UNIQUE INDEX objects_name_ci ON objects (lower(name));
CREATE TABLE views (
  object_id bigint NOT NULL REFERENCES objects(id) ON DELETE CASCADE,
  view_id bigint NOT NULL,
  from_user boolean NOT NULL,
  data bytea NOT NULL,                   -- core/model SerializeView ("RQVW", versioned)
  PRIMARY KEY (object_id, view_id)
);
CREATE TABLE last_seen (
  object_id bigint PRIMARY KEY REFERENCES objects(id) ON DELETE CASCADE,
  timestamp_ns bigint NOT NULL,
  camera_id text NOT NULL,
  polygon bytea NOT NULL,                -- float64 LE x,y pairs, px
  confidence double precision NOT NULL,
  view_id bigint NOT NULL,
  pose_x_m double precision,             -- robot pose; all NULL = unknown
  pose_y_m double precision,
  pose_z_m double precision,
  pose_roll_rad double precision,
  pose_pitch_rad double precision,
  pose_yaw_rad double precision
);
CREATE TABLE changes (
  seq bigserial PRIMARY KEY,
  origin text NOT NULL,                  -- the server that made it
  kind text NOT NULL,                    -- object | view | view_removed | rename | delete
  object_id bigint NOT NULL,
  view_id bigint NOT NULL DEFAULT 0,
  replaced_view_id bigint NOT NULL DEFAULT 0,
  name text,
  committed_at timestamptz NOT NULL DEFAULT now()
);
)sql";

// The versioned migrations: kMigrations[v] brings the schema from version v to v + 1 (version 1
// is the whole schema above). A new schema version appends its step here and bumps
// PostgresObjectStore::kSchemaVersion; reacq-server --migrate applies what a database lacks.
constexpr const char* kMigrationToVersion2 = R"sql(
CREATE TABLE database_epoch (
  epoch text NOT NULL                    -- changed on every restore (deploy/README.md)
);
INSERT INTO database_epoch (epoch) VALUES (gen_random_uuid()::text);
)sql";
// Version 3: camera calibrations (RegisterCamera), shared by the fleet; a change of kind
// 'camera' (name = the camera id) announces each.
constexpr const char* kMigrationToVersion3 = R"sql(
CREATE TABLE cameras (
  camera_id text PRIMARY KEY,
  fx double precision NOT NULL,          -- px; all 0 = an ideal camera
  fy double precision NOT NULL,
  cx double precision NOT NULL,
  cy double precision NOT NULL,
  k1 double precision NOT NULL,          -- distortion, OpenCV's order
  k2 double precision NOT NULL,
  p1 double precision NOT NULL,
  p2 double precision NOT NULL,
  k3 double precision NOT NULL
);
)sql";
constexpr const char* kMigrations[] = {kCreateSchema, kMigrationToVersion2, kMigrationToVersion3};

constexpr const char* kOurTables[] = {"schema_version", "objects",        "views",
                                      "last_seen",      "changes",        "database_epoch",
                                      "cameras"};

std::string ObjectLabel(int64_t id) { return "object " + std::to_string(id); }

// ---- blobs -----------------------------------------------------------------------------------

using point_blob::DecodePoints;
using point_blob::EncodePoints;
using point_blob::GetF64;
using point_blob::PutF64;

pqxx::binarystring Bytes(const std::string& s) { return pqxx::binarystring(s.data(), s.size()); }

std::string ReadBytes(const pqxx::field& f) { return pqxx::binarystring(f).str(); }

// An optional parameter: a C string, NULL when unset (libpqxx 6 has no std::optional).
class Opt {
 public:
  explicit Opt(const std::optional<double>& v) : set_(v.has_value()) {
    if (v) {
      char b[40];
      std::snprintf(b, sizeof b, "%.17g", *v);  // round-trips exactly
      s_ = b;
    }
  }
  explicit Opt(const std::optional<std::string>& v) : s_(v.value_or("")), set_(v.has_value()) {}
  const char* get() const { return set_ ? s_.c_str() : nullptr; }

 private:
  std::string s_;
  bool set_;
};

// ---- errors ----------------------------------------------------------------------------------

class Refused : public std::exception {
 public:
  explicit Refused(Status s) : status_(std::move(s)) {}
  const Status& status() const { return status_; }
  const char* what() const noexcept override { return "refused"; }

 private:
  Status status_;
};

std::string FirstLine(const char* what) {
  std::string s = what;
  const size_t nl = s.find('\n');
  if (nl != std::string::npos) s.resize(nl);
  return s;
}

std::string OriginMadeUp() {
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) std::strcpy(host, "host");
  std::random_device rd;
  return std::string(host) + ":" + std::to_string(getpid()) + ":" + std::to_string(rd() % 100000);
}

// Appends the change and announces it; the caller commits.
void RecordChange(pqxx::transaction_base& tx, const std::string& origin, const std::string& kind,
                  int64_t object_id, int64_t view_id = 0, int64_t replaced = 0,
                  const std::optional<std::string>& name = std::nullopt) {
  tx.exec_params("SELECT pg_advisory_xact_lock($1)", kChangeLockKey);
  const pqxx::row r = tx.exec_params1(
      "INSERT INTO changes (origin, kind, object_id, view_id, replaced_view_id, name) "
      "VALUES ($1, $2, $3, $4, $5, $6) RETURNING seq",
      origin, kind, object_id, view_id, replaced, Opt(name).get());
  tx.exec_params("SELECT pg_notify($1, $2)", std::string(kChannel), r[0].as<std::string>());
}

// The object row, locked until the transaction ends; NOT_FOUND when missing.
int64_t LockObject(pqxx::transaction_base& tx, int64_t object_id) {
  const pqxx::result r =
      tx.exec_params("SELECT next_view_id FROM objects WHERE id = $1 FOR UPDATE", object_id);
  if (r.empty()) throw Refused(NotFound(ObjectLabel(object_id) + " is not stored"));
  return r[0][0].as<int64_t>();
}

void InsertViewRow(pqxx::transaction_base& tx, int64_t object_id, int64_t next_view_id,
                   const View& view) {
  const std::string what = ObjectLabel(object_id) + " view " + std::to_string(view.id);
  Status ok = view_blob::CheckStorable(what, view);
  if (!ok.ok()) throw Refused(ok);
  if (view.id < next_view_id) {
    // Taken now or before (ids are never reused), e.g. by another server that augmented first.
    throw Refused(AlreadyExists(what + ": view id already used (next free id " +
                                std::to_string(next_view_id) + ")"));
  }
  tx.exec_params("INSERT INTO views (object_id, view_id, from_user, data) VALUES ($1, $2, $3, $4)",
                 object_id, view.id, view.from_user, Bytes(SerializeView(view)));
  tx.exec_params("UPDATE objects SET next_view_id = GREATEST(next_view_id, $2) WHERE id = $1",
                 object_id, view.id + 1);
}

int64_t CountViews(pqxx::transaction_base& tx, int64_t object_id) {
  return tx.exec_params1("SELECT count(*) FROM views WHERE object_id = $1", object_id)[0]
      .as<int64_t>();
}

void UpsertLastSeen(pqxx::transaction_base& tx, int64_t object_id, const LastSeen& seen) {
  const auto& p = seen.robot_pose;
  auto opt = [&](double Pose6D::*m) {
    return Opt(p ? std::optional<double>((*p).*m) : std::nullopt);
  };
  // Merged: a record older than the stored one (another server's newer sighting) is dropped.
  tx.exec_params(
      "INSERT INTO last_seen (object_id, timestamp_ns, camera_id, polygon, confidence, view_id, "
      "pose_x_m, pose_y_m, pose_z_m, pose_roll_rad, pose_pitch_rad, pose_yaw_rad) "
      "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12) "
      "ON CONFLICT (object_id) DO UPDATE SET timestamp_ns = EXCLUDED.timestamp_ns, "
      "camera_id = EXCLUDED.camera_id, polygon = EXCLUDED.polygon, "
      "confidence = EXCLUDED.confidence, view_id = EXCLUDED.view_id, "
      "pose_x_m = EXCLUDED.pose_x_m, pose_y_m = EXCLUDED.pose_y_m, pose_z_m = EXCLUDED.pose_z_m, "
      "pose_roll_rad = EXCLUDED.pose_roll_rad, pose_pitch_rad = EXCLUDED.pose_pitch_rad, "
      "pose_yaw_rad = EXCLUDED.pose_yaw_rad "
      "WHERE last_seen.timestamp_ns <= EXCLUDED.timestamp_ns",
      object_id, seen.timestamp_ns, seen.camera_id, Bytes(EncodePoints(seen.polygon)),
      Opt(seen.confidence).get(), seen.view_id, opt(&Pose6D::x_m).get(), opt(&Pose6D::y_m).get(),
      opt(&Pose6D::z_m).get(), opt(&Pose6D::roll_rad).get(), opt(&Pose6D::pitch_rad).get(),
      opt(&Pose6D::yaw_rad).get());
}

// The world estimate goes with the sighting: not written when a newer sighting is stored.
void UpdateWorld(pqxx::transaction_base& tx, int64_t object_id, int64_t timestamp_ns,
                 const WorldEstimate& w) {
  tx.exec_params(
      "UPDATE objects SET world_x_m = $2, world_y_m = $3, world_z_m = $4, world_heading_rad = $5 "
      "WHERE id = $1 AND NOT EXISTS (SELECT 1 FROM last_seen WHERE object_id = $1 AND "
      "timestamp_ns > $6)",
      object_id, Opt(w.x_m).get(), Opt(w.y_m).get(), Opt(w.z_m).get(), Opt(w.heading_rad).get(),
      timestamp_ns);
}

constexpr int kViewsPerFetch = 256;

std::string ReadEpoch(pqxx::transaction_base& tx) {
  const pqxx::result r = tx.exec("SELECT epoch FROM database_epoch");
  return r.empty() ? std::string() : r[0][0].as<std::string>();
}

// A bigint of a binary-format result (network byte order); nullopt when it is not 8 bytes.
std::optional<int64_t> BinaryInt64(const pqxx::field& f) {
  if (f.is_null() || f.size() != 8) return std::nullopt;
  const auto* b = reinterpret_cast<const unsigned char*>(f.c_str());
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v = (v << 8) | b[i];
  return static_cast<int64_t>(v);
}

// Reads objects (all, or one) with their views and last-seen records.
StatusOr<std::vector<Object>> ReadObjects(pqxx::transaction_base& tx, std::optional<int64_t> only) {
  const std::string where = only ? " WHERE id = " + std::to_string(*only) : "";
  const std::string where_object = only ? " WHERE object_id = " + std::to_string(*only) : "";
  std::vector<Object> objects;
  std::map<int64_t, size_t> index;
  for (const pqxx::row& r :
       tx.exec("SELECT id, name, created_ns, next_view_id, world_x_m, world_y_m, world_z_m, "
               "world_heading_rad FROM objects" +
               where + " ORDER BY id")) {
    Object o;
    o.id = r[0].as<int64_t>();
    o.name = r[1].as<std::string>();
    o.created_ns = r[2].as<int64_t>();
    o.next_view_id = r[3].as<int64_t>();
    if (!r[4].is_null()) {
      o.world =
          WorldEstimate{r[4].as<double>(), r[5].as<double>(), r[6].as<double>(), r[7].as<double>()};
    }
    index[o.id] = objects.size();
    objects.push_back(std::move(o));
  }
  // The views (nearly all of the bytes) through a cursor, kViewsPerFetch rows at a time, in
  // binary: the client holds one batch, not the whole database in one result, and bytea comes
  // as its bytes instead of twice as many hex digits. (A unique name: one transaction may read
  // several objects.)
  static std::atomic<uint64_t> cursors{0};
  const std::string cursor = "reacq_views_" + std::to_string(++cursors);
  tx.exec("DECLARE " + cursor +
          " BINARY NO SCROLL CURSOR FOR SELECT object_id, view_id, data FROM views" +
          where_object + " ORDER BY object_id, view_id");
  for (;;) {
    const pqxx::result rows = tx.exec("FETCH " + std::to_string(kViewsPerFetch) + " FROM " + cursor);
    if (rows.empty()) break;
    for (const pqxx::row& r : rows) {
      const std::optional<int64_t> object_id = BinaryInt64(r[0]);
      const std::optional<int64_t> view_id = BinaryInt64(r[1]);
      if (!object_id || !view_id) return DataLoss("views: a row's ids are not 8-byte integers");
      const std::string what = ObjectLabel(*object_id) + " view " + std::to_string(*view_id);
      auto it = index.find(*object_id);
      if (it == index.end()) return DataLoss(what + ": the object row is missing");
      StatusOr<View> view =
          view_blob::Decode(std::string(r[2].c_str(), r[2].size()), *view_id, what);
      if (!view.ok()) return view.status();
      Object& o = objects[it->second];
      o.next_view_id = std::max(o.next_view_id, *view_id + 1);
      o.views.push_back(std::move(*view));
    }
  }
  tx.exec("CLOSE " + cursor);
  for (const pqxx::row& r :
       tx.exec("SELECT object_id, timestamp_ns, camera_id, polygon, confidence, view_id, pose_x_m, "
               "pose_y_m, pose_z_m, pose_roll_rad, pose_pitch_rad, pose_yaw_rad FROM last_seen" +
               where_object)) {
    const int64_t object_id = r[0].as<int64_t>();
    const std::string what = ObjectLabel(object_id) + " last_seen";
    auto it = index.find(object_id);
    if (it == index.end()) return DataLoss(what + ": the object row is missing");
    LastSeen seen;
    seen.timestamp_ns = r[1].as<int64_t>();
    seen.camera_id = r[2].as<std::string>();
    StatusOr<std::vector<cv::Point2d>> polygon = DecodePoints(ReadBytes(r[3]), what + " polygon");
    if (!polygon.ok()) return polygon.status();
    seen.polygon = std::move(*polygon);
    seen.confidence = r[4].as<double>();
    seen.view_id = r[5].as<int64_t>();
    int nulls = 0;
    for (int i = 6; i < 12; ++i) nulls += r[i].is_null() ? 1 : 0;
    if (nulls != 0 && nulls != 6) return DataLoss(what + ": pose columns are partly NULL");
    if (nulls == 0) {
      Pose6D p;
      p.x_m = r[6].as<double>();
      p.y_m = r[7].as<double>();
      p.z_m = r[8].as<double>();
      p.roll_rad = r[9].as<double>();
      p.pitch_rad = r[10].as<double>();
      p.yaw_rad = r[11].as<double>();
      seen.robot_pose = p;
    }
    objects[it->second].last_seen = std::move(seen);
  }
  for (const Object& o : objects) {
    if (o.views.empty()) return DataLoss(ObjectLabel(o.id) + " '" + o.name + "' has no views");
  }
  return objects;
}

// The URI with bounds on a dead peer, unless it sets them itself: a connection attempt takes at
// most `connect_timeout_s`, and a connection whose peer vanished (no RST: a network cut) is
// declared dead after ~10 s (TCP keepalives, tcp_user_timeout) instead of the kernel's minutes,
// because a write in progress holds the engine's lock.
std::string WithConnectionBounds(const std::string& uri, int connect_timeout_s) {
  std::string out = uri;
  auto add = [&](const std::string& key, const std::string& value) {
    if (uri.find(key + "=") != std::string::npos) return;
    out += (out.find('?') == std::string::npos ? "?" : "&") + key + "=" + value;
  };
  if (connect_timeout_s > 0) add("connect_timeout", std::to_string(connect_timeout_s));
  add("keepalives", "1");
  add("keepalives_idle", "5");
  add("keepalives_interval", "2");
  add("keepalives_count", "3");
  add("tcp_user_timeout", "10000");
  // Only a primary: a hot standby (or a server being demoted) is refused at connection time, so
  // that a reconnect after a failover finds the new primary among the URI's hosts instead of
  // staying on a read-only server whose every write fails.
  add("target_session_attrs", "read-write");
  return out;
}

// statement_timeout and lock_timeout for every statement of a session (0 = none).
void ApplySessionBounds(pqxx::connection_base& c, const PostgresStoreOptions& options) {
  pqxx::nontransaction n(c);
  n.exec("SET statement_timeout = " + std::to_string(std::max(0, options.statement_timeout_ms)));
  n.exec("SET lock_timeout = " + std::to_string(std::max(0, options.lock_timeout_ms)));
}

}  // namespace

struct PostgresObjectStore::Connection {
  explicit Connection(const std::string& conninfo) : c(conninfo) {}
  pqxx::connection c;
};

bool IsPostgresUri(const std::string& db) {
  return db.rfind("postgresql://", 0) == 0 || db.rfind("postgres://", 0) == 0;
}

std::string RedactPostgresUri(const std::string& uri) {
  const size_t scheme = uri.find("://");
  if (scheme == std::string::npos) return uri;
  const size_t start = scheme + 3;
  const size_t at = uri.find('@', start);
  const size_t slash = uri.find('/', start);
  if (at == std::string::npos || (slash != std::string::npos && at > slash)) return uri;
  const size_t colon = uri.find(':', start);
  if (colon == std::string::npos || colon > at) return uri;
  return uri.substr(0, colon) + ":***" + uri.substr(at);
}

PostgresObjectStore::PostgresObjectStore(std::string uri, std::string conninfo,
                                         PostgresStoreOptions options, std::string origin)
    : uri_(std::move(uri)),
      conninfo_(std::move(conninfo)),
      options_(std::move(options)),
      origin_(std::move(origin)) {}

PostgresObjectStore::~PostgresObjectStore() { StopFollowing(); }

void PostgresObjectStore::StopFollowing() {
  {
    std::lock_guard<std::mutex> lock(stop_mutex_);
    stop_ = true;
  }
  stop_cv_.notify_all();
  if (follower_.joinable()) follower_.join();
}

StatusOr<std::unique_ptr<PostgresObjectStore>> PostgresObjectStore::Connected(
    const std::string& uri, const PostgresStoreOptions& options) {
  if (!IsPostgresUri(uri)) {
    return InvalidArgument("'" + uri + "' is not a postgresql:// or postgres:// URI");
  }
  std::unique_ptr<PostgresObjectStore> store(
      new PostgresObjectStore(uri, WithConnectionBounds(uri, options.connect_timeout_s), options,
                              options.origin.empty() ? OriginMadeUp() : options.origin));
  {
    std::lock_guard<std::mutex> lock(store->mutex_);
    REACQ_RETURN_IF_ERROR(store->Connect());
  }
  return store;
}

StatusOr<std::unique_ptr<PostgresObjectStore>> PostgresObjectStore::Open(
    const std::string& uri, const PostgresStoreOptions& options) {
  StatusOr<std::unique_ptr<PostgresObjectStore>> store = Connected(uri, options);
  if (!store.ok()) return store.status();
  REACQ_RETURN_IF_ERROR((*store)->InitSchema());
  return store;
}

Status PostgresObjectStore::Connect() {
  try {
    conn_ = std::make_unique<Connection>(conninfo_);
    ApplySessionBounds(conn_->c, options_);
    connected_ = true;
    return Status::Ok();
  } catch (const std::exception& e) {
    conn_.reset();
    connected_ = false;
    return Unavailable("cannot connect to PostgreSQL at " + RedactPostgresUri(uri_) + ": " +
                       FirstLine(e.what()));
  }
}

StatusOr<int> PostgresObjectStore::SchemaVersion(pqxx::transaction_base& tx) {
  const std::string where = "PostgreSQL database " + RedactPostgresUri(uri_);
  tx.exec_params("SELECT pg_advisory_xact_lock($1)", kSchemaLockKey);
  if (!tx.exec1("SELECT to_regclass('schema_version') IS NOT NULL")[0].as<bool>()) {
    for (const char* t : kOurTables) {
      if (tx.exec_params1("SELECT to_regclass($1) IS NOT NULL", std::string(t))[0].as<bool>()) {
        return FailedPrecondition(where + " is not a Reacq object database (it has a table '" +
                                  t + "' but no schema_version table)");
      }
    }
    return 0;
  }
  const pqxx::result r = tx.exec("SELECT version FROM schema_version");
  if (r.empty()) return DataLoss(where + ": the schema_version table is empty");
  return r[0][0].as<int>();
}

namespace {

// Applies the versioned steps after `from` up to `to`, and records the version.
void ApplyMigrations(pqxx::transaction_base& tx, int from, int to) {
  for (int v = from; v < to; ++v) tx.exec(kMigrations[v]);
  if (from == 0) {
    tx.exec_params("INSERT INTO schema_version (version) VALUES ($1)", to);
  } else {
    tx.exec_params("UPDATE schema_version SET version = $1", to);
  }
}

}  // namespace

static_assert(sizeof(kMigrations) / sizeof(kMigrations[0]) ==
                  static_cast<size_t>(PostgresObjectStore::kSchemaVersion),
              "one migration step per schema version");

Status PostgresObjectStore::InitSchema() {
  const std::string where = "PostgreSQL database " + RedactPostgresUri(uri_);
  return Write("initialise schema", [&](pqxx::transaction_base& tx) -> Status {
    StatusOr<int> version = SchemaVersion(tx);
    if (!version.ok()) return version.status();
    if (*version == 0) {
      // An empty database: created here when this role may (a single server, the tests); a
      // serving role without DDL rights is told to run --migrate (the transaction is rolled
      // back whole).
      try {
        ApplyMigrations(tx, 0, kSchemaVersion);
      } catch (const pqxx::insufficient_privilege& e) {
        return FailedPrecondition(where + " has no Reacq schema, and this role may not create it (" +
                                  FirstLine(e.what()) +
                                  "): run reacq-server --migrate --db ... as the database's owner");
      }
      spdlog::info("store: created the Reacq schema (version {}) in {}", kSchemaVersion, where);
      return Status::Ok();
    }
    if (*version != kSchemaVersion) {
      return FailedPrecondition(
          where + " has schema version " + std::to_string(*version) +
          "; this reacq-server reads schema version " + std::to_string(kSchemaVersion) +
          (*version > kSchemaVersion
               ? " (written by a newer reacq-server; upgrade this one)"
               : " (an older schema: run reacq-server --migrate as the database's owner)"));
    }
    return Status::Ok();
  });
}

StatusOr<PostgresObjectStore::Migrated> PostgresObjectStore::Migrate(
    const std::string& uri, const PostgresStoreOptions& options) {
  StatusOr<std::unique_ptr<PostgresObjectStore>> connected = Connected(uri, options);
  if (!connected.ok()) return connected.status();
  std::unique_ptr<PostgresObjectStore> store = std::move(*connected);
  const std::string where = "PostgreSQL database " + RedactPostgresUri(uri);
  Migrated m;
  Status s = store->Write("migrate the schema", [&](pqxx::transaction_base& tx) -> Status {
    // A migration may take long; its lock waits stay bounded (lock_timeout), so that it never
    // queues the serving servers behind it.
    tx.exec("SET LOCAL statement_timeout = 0");
    StatusOr<int> version = store->SchemaVersion(tx);
    if (!version.ok()) return version.status();
    if (*version > kSchemaVersion) {
      return FailedPrecondition(where + " has schema version " + std::to_string(*version) +
                                ", newer than this reacq-server's " +
                                std::to_string(kSchemaVersion) + ": upgrade reacq-server");
    }
    m.from = *version;
    m.to = kSchemaVersion;
    if (m.from < m.to) ApplyMigrations(tx, m.from, m.to);
    return Status::Ok();
  });
  if (!s.ok()) return s;
  if (m.from < m.to) {
    spdlog::info("store: migrated {} from schema version {} to {}", where, m.from, m.to);
  }
  return m;
}

Status PostgresObjectStore::Write(const std::string& what,
                                  const std::function<Status(pqxx::transaction_base& tx)>& body) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!conn_ || !connected_) {
    // Without a follower nobody else reconnects: try once here.
    if (following_ || !Connect().ok()) {
      return Unavailable(what + ": the connection to PostgreSQL (" + RedactPostgresUri(uri_) +
                         ") is lost; changes are refused until it is back (detection goes on "
                         "from memory)");
    }
  }
  try {
    pqxx::work tx(conn_->c);
    Status s = body(tx);
    if (!s.ok()) return s;  // rolled back by the destructor
    tx.commit();
    if (options_.after_commit_for_test) options_.after_commit_for_test(what);
    return Status::Ok();
  } catch (const Refused& r) {
    return r.status();
  } catch (const pqxx::unique_violation& e) {
    return AlreadyExists(what + ": " + FirstLine(e.what()));
  } catch (const pqxx::foreign_key_violation& e) {
    return NotFound(what + ": " + FirstLine(e.what()));
  } catch (const pqxx::in_doubt_error& e) {
    // Memory was not changed (the caller saw a failure), but the database may have been: the
    // follower reloads everything when it reconnects (in_doubt_), so that this server holds
    // what the database holds either way.
    in_doubt_ = true;
    connected_ = false;
    return Unavailable(what +
                       ": the connection broke during the commit; it may or may not have "
                       "happened (this server reloads the database when it reconnects): " +
                       FirstLine(e.what()));
  } catch (const pqxx::broken_connection& e) {
    connected_ = false;
    return Unavailable(what + ": the connection to PostgreSQL is lost: " + FirstLine(e.what()));
  } catch (const pqxx::sql_error& e) {
    const std::string state = e.sqlstate();
    if (!conn_->c.is_open() || state.rfind("08", 0) == 0 || state.rfind("57P", 0) == 0) {
      connected_ = false;
      return Unavailable(what + ": PostgreSQL is unavailable: " + FirstLine(e.what()));
    }
    if (state == "25006") {
      // A read-only server (a standby, or a primary demoted under us): reconnect, which
      // target_session_attrs=read-write sends to a primary (or refuses until there is one).
      connected_ = false;
      return Unavailable(what + ": the PostgreSQL server is read-only (a standby?); reconnecting "
                         "to a primary: " + FirstLine(e.what()));
    }
    if (state == "57014" || state == "55P03") {
      // Rolled back: nothing of it happened.
      return Unavailable(what + ": PostgreSQL did not finish in time (" +
                         (state == "55P03"
                              ? "lock_timeout " + std::to_string(options_.lock_timeout_ms) +
                                    " ms: a lock held by another session"
                              : "statement_timeout " +
                                    std::to_string(options_.statement_timeout_ms) + " ms") +
                         "), retry: " + FirstLine(e.what()));
    }
    if (state == "40001" || state == "40P01") {
      return Unavailable(what +
                         ": conflict with a concurrent change, retry: " + FirstLine(e.what()));
    }
    return Internal(what + ": " + FirstLine(e.what()) + " (SQLSTATE " + state + ")");
  } catch (const std::exception& e) {
    if (conn_ && !conn_->c.is_open()) {
      connected_ = false;
      return Unavailable(what + ": the connection to PostgreSQL is lost: " + FirstLine(e.what()));
    }
    return Internal(what + ": " + FirstLine(e.what()));
  }
}

StatusOr<std::vector<Object>> PostgresObjectStore::LoadAll() {
  StatusOr<std::vector<Object>> out = Internal("not loaded");
  Status s = Write("load objects", [&](pqxx::transaction_base& tx) -> Status {
    // One snapshot for the data, the change sequence number it includes and the epoch.
    tx.exec("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY");
    tx.exec("SET LOCAL statement_timeout = 0");  // a large database takes as long as it takes
    const int64_t seq = tx.exec1("SELECT COALESCE(max(seq), 0) FROM changes")[0].as<int64_t>();
    const std::string epoch = ReadEpoch(tx);
    out = ReadObjects(tx, std::nullopt);
    if (out.ok()) {
      loaded_seq_ = seq;
      if (applied_seq_ < seq) applied_seq_ = seq;
      std::lock_guard<std::mutex> lock(epoch_mutex_);
      epoch_ = epoch;
    }
    return out.status();
  });
  if (!s.ok()) return s;
  return out;
}

StatusOr<std::optional<Object>> PostgresObjectStore::LoadObject(int64_t object_id) {
  std::optional<Object> out;
  Status s = Write("load " + ObjectLabel(object_id), [&](pqxx::transaction_base& tx) -> Status {
    StatusOr<std::vector<Object>> objects = ReadObjects(tx, object_id);
    if (!objects.ok()) return objects.status();
    if (!objects->empty()) out = std::move((*objects)[0]);
    return Status::Ok();
  });
  if (!s.ok()) return s;
  return out;
}

static CameraCalibration CalibrationFromRow(const pqxx::row& r, int first) {
  CameraCalibration c;
  c.fx = r[first].as<double>();
  c.fy = r[first + 1].as<double>();
  c.cx = r[first + 2].as<double>();
  c.cy = r[first + 3].as<double>();
  for (int k = 0; k < 5; ++k) c.distortion[static_cast<size_t>(k)] = r[first + 4 + k].as<double>();
  return c;
}

Status PostgresObjectStore::SaveCamera(const std::string& camera_id,
                                       const CameraCalibration& c) {
  return Write("save camera '" + camera_id + "'", [&](pqxx::transaction_base& tx) -> Status {
    tx.exec_params(
        "INSERT INTO cameras (camera_id, fx, fy, cx, cy, k1, k2, p1, p2, k3) "
        "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10) ON CONFLICT (camera_id) DO UPDATE SET "
        "fx = $2, fy = $3, cx = $4, cy = $5, k1 = $6, k2 = $7, p1 = $8, p2 = $9, k3 = $10",
        camera_id, c.fx, c.fy, c.cx, c.cy, c.distortion[0], c.distortion[1], c.distortion[2],
        c.distortion[3], c.distortion[4]);
    RecordChange(tx, origin_, "camera", 0, 0, 0, camera_id);
    return Status::Ok();
  });
}

StatusOr<std::vector<CameraRecord>> PostgresObjectStore::LoadCameras() {
  std::vector<CameraRecord> out;
  Status s = Write("load cameras", [&](pqxx::transaction_base& tx) -> Status {
    for (const pqxx::row& r :
         tx.exec("SELECT camera_id, fx, fy, cx, cy, k1, k2, p1, p2, k3 FROM cameras ORDER BY 1")) {
      out.push_back({r[0].as<std::string>(), CalibrationFromRow(r, 1)});
    }
    return Status::Ok();
  });
  if (!s.ok()) return s;
  return out;
}

StatusOr<int64_t> PostgresObjectStore::NewObjectId(int64_t /*proposed*/) {
  int64_t id = 0;
  Status s = Write("allocate an object id", [&](pqxx::transaction_base& tx) -> Status {
    id = tx.exec1("SELECT nextval('object_ids')")[0].as<int64_t>();
    return Status::Ok();
  });
  if (!s.ok()) return s;
  return id;
}

Status PostgresObjectStore::InsertObject(const Object& object) {
  const std::string what = "insert " + ObjectLabel(object.id);
  if (object.name.empty()) return InvalidArgument(ObjectLabel(object.id) + ": empty name");
  for (const View& v : object.views) {
    REACQ_RETURN_IF_ERROR(
        view_blob::CheckStorable(ObjectLabel(object.id) + " view " + std::to_string(v.id), v));
  }
  return Write(what, [&](pqxx::transaction_base& tx) -> Status {
    const pqxx::result existing =
        tx.exec_params("SELECT id, name FROM objects WHERE id = $1 OR lower(name) = lower($2)",
                       object.id, object.name);
    for (const pqxx::row& r : existing) {
      if (r[0].as<int64_t>() == object.id) {
        return AlreadyExists(ObjectLabel(object.id) + " is already stored");
      }
      return AlreadyExists("an object named '" + r[1].as<std::string>() +
                           "' is already stored (id " + r[0].as<std::string>() + ")");
    }
    int64_t next_view_id = object.next_view_id;
    for (const View& v : object.views) next_view_id = std::max(next_view_id, v.id + 1);
    const auto& w = object.world;
    // ON CONFLICT DO NOTHING: a concurrent insert of the name (another server's Teach) is waited
    // for; when it commits, this one inserts nothing and reports the winner.
    const pqxx::result inserted = tx.exec_params(
        "INSERT INTO objects (id, name, created_ns, next_view_id, world_x_m, world_y_m, "
        "world_z_m, world_heading_rad) VALUES ($1, $2, $3, $4, $5, $6, $7, $8) "
        "ON CONFLICT DO NOTHING RETURNING id",
        object.id, object.name, object.created_ns, next_view_id,
        Opt(w ? std::optional<double>(w->x_m) : std::nullopt).get(),
        Opt(w ? std::optional<double>(w->y_m) : std::nullopt).get(),
        Opt(w ? std::optional<double>(w->z_m) : std::nullopt).get(),
        Opt(w ? std::optional<double>(w->heading_rad) : std::nullopt).get());
    if (inserted.empty()) {
      const pqxx::result r =
          tx.exec_params("SELECT id, name FROM objects WHERE lower(name) = lower($1)", object.name);
      if (!r.empty()) {
        return AlreadyExists("an object named '" + r[0][1].as<std::string>() +
                             "' is already stored (id " + r[0][0].as<std::string>() + ")");
      }
      return AlreadyExists(ObjectLabel(object.id) + " is already stored");
    }
    for (const View& v : object.views) {
      tx.exec_params(
          "INSERT INTO views (object_id, view_id, from_user, data) VALUES ($1, $2, $3, $4)",
          object.id, v.id, v.from_user, Bytes(SerializeView(v)));
    }
    if (object.last_seen) UpsertLastSeen(tx, object.id, *object.last_seen);
    // An id given by the caller (not from NewObjectId) is never handed out by the sequence.
    tx.exec_params(
        "SELECT setval('object_ids', $1) FROM object_ids WHERE last_value < $1 OR NOT is_called",
        object.id);
    RecordChange(tx, origin_, "object", object.id);
    return Status::Ok();
  });
}

Status PostgresObjectStore::InsertView(int64_t object_id, const View& view) {
  return Write("insert " + ObjectLabel(object_id) + " view " + std::to_string(view.id),
               [&](pqxx::transaction_base& tx) -> Status {
                 const int64_t next = LockObject(tx, object_id);
                 if (!view.from_user && options_.max_views > 0) {
                   const int64_t n = CountViews(tx, object_id);
                   if (n >= options_.max_views) {
                     return FailedPrecondition(ObjectLabel(object_id) + " has " +
                                               std::to_string(n) + " views, the cap (max_views " +
                                               std::to_string(options_.max_views) +
                                               "): replace one instead");
                   }
                 }
                 InsertViewRow(tx, object_id, next, view);
                 RecordChange(tx, origin_, "view", object_id, view.id);
                 return Status::Ok();
               });
}

Status PostgresObjectStore::ReplaceView(int64_t object_id, const View& view,
                                        int64_t replaced_view_id) {
  const std::string what = ObjectLabel(object_id) + " view " + std::to_string(replaced_view_id);
  return Write("replace " + what, [&](pqxx::transaction_base& tx) -> Status {
    const int64_t next = LockObject(tx, object_id);
    const pqxx::result gone =
        tx.exec_params("DELETE FROM views WHERE object_id = $1 AND view_id = $2 RETURNING view_id",
                       object_id, replaced_view_id);
    if (gone.empty()) return NotFound(what + " is not stored (replaced or removed meanwhile?)");
    InsertViewRow(tx, object_id, next, view);
    RecordChange(tx, origin_, "view", object_id, view.id, replaced_view_id);
    return Status::Ok();
  });
}

Status PostgresObjectStore::DeleteView(int64_t object_id, int64_t view_id) {
  const std::string what = ObjectLabel(object_id) + " view " + std::to_string(view_id);
  return Write("delete " + what, [&](pqxx::transaction_base& tx) -> Status {
    const pqxx::result gone =
        tx.exec_params("DELETE FROM views WHERE object_id = $1 AND view_id = $2 RETURNING view_id",
                       object_id, view_id);
    if (gone.empty()) return NotFound(what + " is not stored");
    RecordChange(tx, origin_, "view_removed", object_id, view_id);
    return Status::Ok();
  });
}

Status PostgresObjectStore::DeleteObject(int64_t object_id) {
  return Write("delete " + ObjectLabel(object_id), [&](pqxx::transaction_base& tx) -> Status {
    const pqxx::result gone =
        tx.exec_params("DELETE FROM objects WHERE id = $1 RETURNING id", object_id);
    if (gone.empty()) return NotFound(ObjectLabel(object_id) + " is not stored");
    RecordChange(tx, origin_, "delete", object_id);
    return Status::Ok();
  });
}

Status PostgresObjectStore::RenameObject(int64_t object_id, const std::string& new_name) {
  if (new_name.empty()) return InvalidArgument(ObjectLabel(object_id) + ": empty new name");
  return Write("rename " + ObjectLabel(object_id), [&](pqxx::transaction_base& tx) -> Status {
    const pqxx::result other =
        tx.exec_params("SELECT id, name FROM objects WHERE lower(name) = lower($1) AND id <> $2",
                       new_name, object_id);
    if (!other.empty()) {
      return AlreadyExists("an object named '" + other[0][1].as<std::string>() +
                           "' is already stored (id " + other[0][0].as<std::string>() + ")");
    }
    const pqxx::result r = tx.exec_params("UPDATE objects SET name = $2 WHERE id = $1 RETURNING id",
                                          object_id, new_name);
    if (r.empty()) return NotFound(ObjectLabel(object_id) + " is not stored");
    RecordChange(tx, origin_, "rename", object_id, 0, 0, new_name);
    return Status::Ok();
  });
}

Status PostgresObjectStore::UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                                           const std::optional<WorldEstimate>& world) {
  return Write("store last_seen of " + ObjectLabel(object_id),
               [&](pqxx::transaction_base& tx) -> Status {
                 if (tx.exec_params("SELECT 1 FROM objects WHERE id = $1", object_id).empty()) {
                   return NotFound(ObjectLabel(object_id) + " is not stored");
                 }
                 if (world) UpdateWorld(tx, object_id, last_seen.timestamp_ns, *world);
                 UpsertLastSeen(tx, object_id, last_seen);
                 return Status::Ok();
               });
}

Status PostgresObjectStore::UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                                                std::vector<int64_t>* not_found) {
  if (updates.empty()) return Status::Ok();
  std::vector<int64_t> missing;
  Status s = Write("store last_seen of a frame", [&](pqxx::transaction_base& tx) -> Status {
    missing.clear();
    for (const LastSeenUpdate& u : updates) {
      // KEY SHARE: a concurrent delete of the object waits for this commit instead of failing it.
      if (tx.exec_params("SELECT 1 FROM objects WHERE id = $1 FOR KEY SHARE", u.object_id)
              .empty()) {
        missing.push_back(u.object_id);
        continue;
      }
      if (u.world) UpdateWorld(tx, u.object_id, u.last_seen.timestamp_ns, *u.world);
      UpsertLastSeen(tx, u.object_id, u.last_seen);
    }
    return Status::Ok();
  });
  if (s.ok() && not_found) not_found->insert(not_found->end(), missing.begin(), missing.end());
  return s;
}

// ---- following other servers' changes ----------------------------------------------------------

namespace {

class Receiver : public pqxx::notification_receiver {
 public:
  Receiver(pqxx::connection_base& c, bool* flag)
      : pqxx::notification_receiver(c, kChannel), flag_(flag) {}
  void operator()(const std::string& /*payload*/, int /*backend_pid*/) override { *flag_ = true; }

 private:
  bool* flag_;
};

}  // namespace

void PostgresObjectStore::StartFollowing(std::function<void(const StoreChange&)> apply,
                                         std::function<void(bool connected)> on_state,
                                         std::optional<int64_t> after_seq,
                                         std::function<void(std::vector<Object>)> reload) {
  if (follower_.joinable()) return;
  apply_ = std::move(apply);
  on_state_ = std::move(on_state);
  reload_ = std::move(reload);
  if (after_seq) applied_seq_ = *after_seq;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    following_ = true;
  }
  follower_ = std::thread([this] { FollowLoop(); });
}

bool PostgresObjectStore::CatchUp(pqxx::connection_base& conn) {
  for (;;) {
    std::vector<StoreChange> batch;
    bool gap = false;
    int64_t pruned_up_to = 0;
    {
      pqxx::work tx(conn);
      const pqxx::result rows = tx.exec_params(
          "SELECT seq, origin, kind, object_id, view_id, replaced_view_id, name FROM changes "
          "WHERE seq > $1 ORDER BY seq LIMIT 500",
          applied_seq_.load());
      int64_t position = applied_seq_.load();  // the last change seen, in this batch or before
      for (const pqxx::row& r : rows) {
        StoreChange c;
        c.seq = r[0].as<int64_t>();
        const std::string origin = r[1].as<std::string>();
        const std::string kind = r[2].as<std::string>();
        c.object_id = r[3].as<int64_t>();
        c.view_id = r[4].as<int64_t>();
        c.replaced_view_id = r[5].as<int64_t>();
        if (!r[6].is_null()) c.name = r[6].as<std::string>();
        if (kind == "pruned") {
          // The changes up to object_id were deleted (PruneChanges). Some after our position
          // among them: they are lost to us, so the whole database is read again.
          if (c.object_id > position) {
            gap = true;
            pruned_up_to = c.object_id;
            break;
          }
          c.object_id = -1;  // pruned behind us: only the sequence number advances
          position = c.seq;
          batch.push_back(std::move(c));
          continue;
        }
        position = c.seq;
        if (origin == origin_) {
          batch.push_back(std::move(c));
          batch.back().kind = StoreChange::Kind::kObjectAdded;
          batch.back().object_id = -1;  // own change: only the sequence number advances
          continue;
        }
        if (kind == "object") {
          c.kind = StoreChange::Kind::kObjectAdded;
          StatusOr<std::vector<Object>> o = ReadObjects(tx, c.object_id);
          if (!o.ok()) {
            spdlog::warn("follow: change {}: cannot read {}: {}", c.seq, ObjectLabel(c.object_id),
                         o.status().ToString());
          } else if (!o->empty()) {
            c.object = std::move((*o)[0]);
          }
        } else if (kind == "view") {
          c.kind = StoreChange::Kind::kViewAdded;
          const pqxx::result v =
              tx.exec_params("SELECT data FROM views WHERE object_id = $1 AND view_id = $2",
                             c.object_id, c.view_id);
          if (!v.empty()) {
            StatusOr<View> view = DeserializeView(ReadBytes(v[0][0]));
            if (view.ok()) {
              c.view = std::move(*view);
            } else {
              spdlog::warn("follow: change {}: {} view {}: {}", c.seq, ObjectLabel(c.object_id),
                           c.view_id, view.status().ToString());
            }
          }
        } else if (kind == "view_removed") {
          c.kind = StoreChange::Kind::kViewRemoved;
        } else if (kind == "rename") {
          c.kind = StoreChange::Kind::kRenamed;
        } else if (kind == "delete") {
          c.kind = StoreChange::Kind::kObjectDeleted;
        } else if (kind == "camera") {
          c.kind = StoreChange::Kind::kCameraRegistered;
          const pqxx::result cam = tx.exec_params(
              "SELECT fx, fy, cx, cy, k1, k2, p1, p2, k3 FROM cameras WHERE camera_id = $1",
              c.name);
          if (!cam.empty()) c.camera = CalibrationFromRow(cam[0], 0);
        } else {
          spdlog::warn("follow: change {} of unknown kind '{}' skipped", c.seq, kind);
          c.object_id = -1;
        }
        batch.push_back(std::move(c));
      }
      tx.commit();
    }
    if (gap) {
      FullReload(conn, "the change log was pruned up to change " + std::to_string(pruned_up_to) +
                           " while this server was at change " +
                           std::to_string(applied_seq_.load()));
      continue;
    }
    for (const StoreChange& c : batch) {
      if (c.object_id >= 0 && apply_) apply_(c);
      applied_seq_ = c.seq;
    }
    if (batch.size() < 500) return true;
  }
}

void PostgresObjectStore::FullReload(pqxx::connection_base& conn, const std::string& why) {
  int64_t seq = 0;
  std::string epoch;
  StatusOr<std::vector<Object>> objects = Internal("not read");
  {
    pqxx::work tx(conn);
    tx.exec("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY");
    tx.exec("SET LOCAL statement_timeout = 0");
    seq = tx.exec1("SELECT COALESCE(max(seq), 0) FROM changes")[0].as<int64_t>();
    epoch = ReadEpoch(tx);
    objects = ReadObjects(tx, std::nullopt);
    tx.commit();
  }
  if (!objects.ok()) {
    // Not applied: the follower stays where it was and tries again after a reconnect.
    throw std::runtime_error("full reload (" + why + "): " + objects.status().ToString());
  }
  spdlog::warn("store: {}: reloading all {} objects (as of change {})", why, objects->size(), seq);
  if (reload_) reload_(std::move(*objects));
  ++full_reloads_;
  // From the reload's position, even below the old one (a restore that lost commits).
  applied_seq_ = seq;
  std::lock_guard<std::mutex> lock(epoch_mutex_);
  epoch_ = epoch;
}

void PostgresObjectStore::CheckEpoch(pqxx::connection_base& conn) {
  int64_t max_seq = 0;
  std::string epoch;
  bool read_only = false;
  {
    pqxx::work tx(conn);
    max_seq = tx.exec1("SELECT COALESCE(max(seq), 0) FROM changes")[0].as<int64_t>();
    epoch = ReadEpoch(tx);
    read_only = tx.exec1("SELECT current_setting('transaction_read_only')")[0].as<std::string>() ==
                "on";
    tx.commit();
  }
  if (read_only) {
    // A primary demoted (fenced with default_transaction_read_only) under this live
    // connection: it no longer receives the fleet's changes. Reconnect, which
    // target_session_attrs=read-write sends to the writable host, even if this server has
    // nothing to write (a write would find it too: SQLSTATE 25006).
    throw pqxx::broken_connection("the PostgreSQL server became read-only (a primary demoted "
                                  "under this connection?); reconnecting to a writable host");
  }
  std::string held;
  {
    std::lock_guard<std::mutex> lock(epoch_mutex_);
    held = epoch_;
  }
  if (!held.empty() && epoch != held) {
    FullReload(conn, "the database epoch changed from " + held + " to " + epoch +
                         " (a restore from a backup)");
  } else if (max_seq < applied_seq_.load()) {
    // The log ends before what this server applied: commits it saw are gone (a failover to a
    // standby that lacked them, a restore whose epoch was not changed).
    FullReload(conn, "the change log ends at change " + std::to_string(max_seq) +
                         ", before this server's change " + std::to_string(applied_seq_.load()) +
                         " (commits lost by a failover or a restore)");
  }
}

StatusOr<int64_t> PostgresObjectStore::PruneChanges(int64_t older_than_s) {
  int64_t deleted = 0;
  Status s = Write("prune the change log", [&](pqxx::transaction_base& tx) -> Status {
    // In change order with the writers (they append under the same lock).
    tx.exec_params("SELECT pg_advisory_xact_lock($1)", kChangeLockKey);
    const pqxx::row r = tx.exec_params1(
        "SELECT max(seq) FROM changes WHERE committed_at < now() - make_interval(secs => $1)",
        static_cast<double>(std::max<int64_t>(0, older_than_s)));
    if (r[0].is_null()) return Status::Ok();
    const int64_t up_to = r[0].as<int64_t>();
    deleted = tx.exec_params("DELETE FROM changes WHERE seq <= $1", up_to).affected_rows();
    // The marker: a follower that meets it with a position below up_to has missed changes.
    tx.exec_params(
        "INSERT INTO changes (origin, kind, object_id) VALUES ($1, 'pruned', $2)", origin_, up_to);
    return Status::Ok();
  });
  if (!s.ok()) return s;
  if (deleted > 0) spdlog::info("store: pruned {} changes from the change log", deleted);
  return deleted;
}

void PostgresObjectStore::FollowLoop() {
  auto stopping = [this](std::chrono::milliseconds wait) {
    std::unique_lock<std::mutex> lock(stop_mutex_);
    return stop_cv_.wait_for(lock, wait, [this] { return stop_; });
  };
  std::chrono::milliseconds backoff(100);
  bool was_connected = connected_.load();
  // The first prune a while after the start: not every server of a rollout at once.
  auto next_prune = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  auto next_epoch_check = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!stopping(std::chrono::milliseconds(0))) {
    std::unique_ptr<pqxx::connection> conn;
    try {
      conn = std::make_unique<pqxx::connection>(conninfo_);
      ApplySessionBounds(*conn, options_);
      bool notified = false;
      Receiver receiver(*conn, &notified);
      // The epoch first (a restored database is reloaded, not followed), then the missed changes
      // (LISTEN is already on: nothing falls between), then the writer.
      CheckEpoch(*conn);
      if (in_doubt_.exchange(false)) {
        try {
          FullReload(*conn, "a commit of this server's was in doubt (the connection broke "
                            "during it)");
        } catch (...) {
          in_doubt_ = true;  // still to do, at the next reconnect
          throw;
        }
      }
      CatchUp(*conn);
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!conn_ || !connected_ || !conn_->c.is_open()) {
          Status s = Connect();
          if (!s.ok()) throw pqxx::broken_connection(s.message());
        }
      }
      CatchUp(*conn);  // what was written between the first catch-up and the writer's return
      if (!was_connected) {
        spdlog::info("store: connected to PostgreSQL {}; resynchronised up to change {}",
                     RedactPostgresUri(uri_), applied_seq_.load());
      }
      was_connected = true;
      if (on_state_) on_state_(true);
      backoff = std::chrono::milliseconds(100);
      while (!stopping(std::chrono::milliseconds(0))) {
        notified = false;
        conn->await_notification(0, 200 * 1000);
        if (!conn->is_open()) throw pqxx::broken_connection("connection closed");
        // Poll every 200 ms too: cheap, and it notices a dead connection.
        CatchUp(*conn);
        if (!connected_) throw pqxx::broken_connection("the write connection broke");
        if (std::chrono::steady_clock::now() >= next_epoch_check) {
          next_epoch_check = std::chrono::steady_clock::now() + std::chrono::seconds(5);
          CheckEpoch(*conn);
        }
        if (options_.change_retention_s > 0 &&
            std::chrono::steady_clock::now() >= next_prune) {
          next_prune = std::chrono::steady_clock::now() +
                       std::chrono::seconds(std::max(1, options_.prune_interval_s));
          StatusOr<int64_t> pruned = PruneChanges(options_.change_retention_s);
          if (!pruned.ok()) spdlog::warn("store: {}", pruned.status().ToString());
        }
      }
      return;
    } catch (const std::exception& e) {
      if (was_connected) {
        spdlog::warn(
            "store: lost PostgreSQL {}: {}; changes refused, detection goes on from "
            "memory; reconnecting",
            RedactPostgresUri(uri_), FirstLine(e.what()));
      }
      {
        std::lock_guard<std::mutex> lock(mutex_);
        connected_ = false;
        conn_.reset();
      }
      if (was_connected && on_state_) on_state_(false);
      was_connected = false;
    }
    if (stopping(backoff)) return;
    backoff = std::min(backoff * 2, std::chrono::milliseconds(2000));
  }
}

}  // namespace reacq
