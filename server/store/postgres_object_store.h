// The PostgreSQL implementation of the engine's ObjectStore, for a fleet: several reacq-servers
// share one database (selected by `--db postgresql://...` or `postgres://...`, a libpq URI).
//
// Tables (schema_version, objects, views, last_seen, changes, database_epoch, cameras) are
// created on first use, or by --migrate. Views are bytea in the versioned blob format of
// core/model (SerializeView); a database of another schema version is refused with
// FAILED_PRECONDITION, untouched.
//
// Durability: every call is one transaction, committed before the call returns OK.
// Concurrency between servers:
//  - object ids come from a sequence (never reused); view ids are never reused either
//    (objects.next_view_id, checked inside the transaction);
//  - names are unique case-insensitively by a unique index on lower(name): the loser of a race
//    gets ALREADY_EXISTS;
//  - adding or replacing a view locks the object row (SELECT ... FOR UPDATE) and checks the
//    per-object cap (max_views) inside the same transaction, so two servers augmenting one object
//    at once never exceed it;
//  - last-seen records are merged: the newest timestamp wins.
// Change propagation: every committed change (object taught, view added / replaced / removed,
// rename, delete) is recorded in the `changes` table with a sequence number, in commit order, and
// announced with NOTIFY reacq_changes. StartFollowing() runs a thread that LISTENs, applies the
// changes of other servers (by sequence number: after a lost connection it resynchronises from
// the last one it applied) and reconnects with backoff. While the connection is lost every write
// fails fast with UNAVAILABLE.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/common/status.h"
#include "core/model/model.h"
#include "core/store/object_store.h"

namespace pqxx {
class connection_base;
class transaction_base;
}  // namespace pqxx

namespace reacq {

struct PostgresStoreOptions {
  // The per-object cap on views for views not made by the user (augmentation): an InsertView of
  // such a view into an object that already has max_views views is FAILED_PRECONDITION. 0 = none.
  int max_views = 0;
  // Who writes: recorded with each change so that a server skips its own. Empty = made up
  // (host, pid and a random number).
  std::string origin;
  // Seconds a connection attempt may take (added to the URI unless it has connect_timeout).
  int connect_timeout_s = 3;
  // Bounds on one statement and on one wait for a lock (SET on every connection; 0 = none), so
  // that an operator's ALTER TABLE or a stuck peer holding the change lock makes a write fail
  // UNAVAILABLE instead of stalling the engine. Loading (LoadAll, a follower's full reload) has
  // no statement bound: a large database takes as long as it takes.
  int statement_timeout_ms = 5000;
  int lock_timeout_ms = 2000;
  // The change log is pruned of changes older than this (0 = never), every prune_interval_s, by
  // the follower thread. A follower whose position was pruned (it was away longer) reloads every
  // object instead of resuming.
  int64_t change_retention_s = 7 * 24 * 3600;
  int prune_interval_s = 600;

  // Tests only: called after each write's COMMIT returned, with the write's name; it may throw
  // pqxx::in_doubt_error, which is what libpq gives when the connection breaks before COMMIT's
  // answer arrives (the commit then happened, and the server does not know it).
  std::function<void(const std::string& what)> after_commit_for_test;
};

// One committed change of another server, as StartFollowing hands it over.
struct StoreChange {
  enum class Kind {
    kObjectAdded,
    kViewAdded,
    kViewRemoved,
    kRenamed,
    kObjectDeleted,
    kCameraRegistered
  };
  int64_t seq = 0;
  Kind kind = Kind::kObjectAdded;
  int64_t object_id = 0;
  int64_t view_id = 0;           // kViewAdded, kViewRemoved
  int64_t replaced_view_id = 0;  // kViewAdded: the view it replaced, 0 = none
  std::string name;              // kRenamed; kCameraRegistered: the camera id
  std::optional<Object> object;  // kObjectAdded: as stored now (unset when deleted since)
  std::optional<View> view;      // kViewAdded: as stored (unset when removed since)
  std::optional<CameraCalibration> camera;  // kCameraRegistered: as stored now
};

// True for "postgresql://..." and "postgres://...": what selects this store.
bool IsPostgresUri(const std::string& db);
// The URI without its password, for logs and GetServerInfo.
std::string RedactPostgresUri(const std::string& uri);

class PostgresObjectStore : public ObjectStore {
 public:
  // 1: the schema; 2: database_epoch; 3: cameras.
  static constexpr int kSchemaVersion = 3;

  // Connects, creates the tables when the database has none (and the role may: else
  // FAILED_PRECONDITION saying to run --migrate), checks the schema version.
  // Errors: UNAVAILABLE (cannot connect), FAILED_PRECONDITION (another schema version, or tables
  // that are not Reacq's), INVALID_ARGUMENT (not a postgres URI).
  static StatusOr<std::unique_ptr<PostgresObjectStore>> Open(
      const std::string& uri, const PostgresStoreOptions& options = {});

  // reacq-server --migrate: brings the database to kSchemaVersion, applying the versioned steps
  // (kMigrations: version 1 creates the schema) after the one it is at, in one transaction with
  // the version it reaches (from = 0: there was no schema). Refuses a newer version and tables that
  // are not Reacq's. Run as the database's owner; serving then needs no DDL rights.
  struct Migrated {
    int from = 0;
    int to = 0;
  };
  static StatusOr<Migrated> Migrate(const std::string& uri,
                                    const PostgresStoreOptions& options = {});
  ~PostgresObjectStore() override;
  PostgresObjectStore(const PostgresObjectStore&) = delete;
  PostgresObjectStore& operator=(const PostgresObjectStore&) = delete;

  StatusOr<std::vector<Object>> LoadAll() override;
  StatusOr<std::optional<Object>> LoadObject(int64_t object_id) override;
  StatusOr<int64_t> NewObjectId(int64_t proposed) override;
  Status InsertObject(const Object& object) override;
  Status InsertView(int64_t object_id, const View& view) override;
  Status DeleteView(int64_t object_id, int64_t view_id) override;
  Status ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id) override;
  Status DeleteObject(int64_t object_id) override;
  Status RenameObject(int64_t object_id, const std::string& new_name) override;
  Status UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                        const std::optional<WorldEstimate>& world) override;
  Status UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                             std::vector<int64_t>* not_found = nullptr) override;
  Status SaveCamera(const std::string& camera_id, const CameraCalibration& calibration) override;
  StatusOr<std::vector<CameraRecord>> LoadCameras() override;
  bool SharedWithOtherServers() const override { return true; }

  // Starts the thread that applies other servers' changes after `after_seq` (by default the
  // sequence number LoadAll saw) through `apply`, in commit order, and that reconnects after a
  // lost connection (writes are refused with UNAVAILABLE until it has reconnected and applied
  // what it missed). `on_state(true/false)` is told when the connection is back / lost.
  // `reload(objects)` is called instead when the changes after the follower's position were
  // pruned from the log: `objects` is the whole database at the sequence number it goes on from
  // (the caller replaces what it holds).
  // Call once; the thread stops in the destructor.
  void StartFollowing(std::function<void(const StoreChange&)> apply,
                      std::function<void(bool connected)> on_state = nullptr,
                      std::optional<int64_t> after_seq = std::nullopt,
                      std::function<void(std::vector<Object>)> reload = nullptr);

  // Deletes the changes committed more than `older_than_s` ago, leaving a marker of the highest
  // sequence number deleted (a follower behind it reloads fully). Returns how many were deleted.
  // The follower calls it every prune_interval_s with change_retention_s.
  StatusOr<int64_t> PruneChanges(int64_t older_than_s);

  // Stops the follower thread (before the engine it applies to goes). Idempotent.
  void StopFollowing();

  // The highest change sequence number seen by LoadAll, and the last one the follower applied.
  int64_t loaded_seq() const { return loaded_seq_.load(); }
  int64_t applied_seq() const { return applied_seq_.load(); }
  bool connected() const { return connected_.load(); }
  // How often the follower reloaded fully (its position pruned, the epoch changed, the log
  // went backwards, a commit of this server's was in doubt).
  int64_t full_reloads() const { return full_reloads_.load(); }
  const std::string& origin() const { return origin_; }
  const std::string& uri() const { return uri_; }

 private:
  // A store on `uri`, connected, its schema not yet checked (Open and Migrate).
  static StatusOr<std::unique_ptr<PostgresObjectStore>> Connected(
      const std::string& uri, const PostgresStoreOptions& options);
  PostgresObjectStore(std::string uri, std::string conninfo, PostgresStoreOptions options,
                      std::string origin);
  Status Connect();  // the write connection; mutex_ held
  Status InitSchema();
  // The schema version (0 = none) under the schema lock; FAILED_PRECONDITION for foreign tables.
  StatusOr<int> SchemaVersion(pqxx::transaction_base& tx);
  // Runs `body` in one transaction on the write connection, committing when it returns OK.
  Status Write(const std::string& what,
               const std::function<Status(pqxx::transaction_base& tx)>& body);
  void FollowLoop();
  // Applies the changes after applied_seq_ on `conn`; false when the connection broke.
  bool CatchUp(pqxx::connection_base& conn);
  // Reads every object in one snapshot and hands them to reload_ (`why`: the change log was
  // pruned past applied_seq_, the epoch changed, the log went backwards); the follower goes on
  // from that snapshot's position and epoch. Throws when it cannot.
  void FullReload(pqxx::connection_base& conn, const std::string& why);
  // A full reload when the database's epoch is not the one loaded (a restore), or when its
  // change log ends before applied_seq_ (commits lost).
  void CheckEpoch(pqxx::connection_base& conn);

  const std::string uri_;
  const std::string conninfo_;
  const PostgresStoreOptions options_;
  const std::string origin_;

  std::mutex mutex_;  // the write connection
  struct Connection;  // a pqxx::connection
  std::unique_ptr<Connection> conn_;
  std::atomic<bool> connected_{false};
  std::atomic<int64_t> loaded_seq_{0};
  std::atomic<int64_t> applied_seq_{0};

  std::function<void(const StoreChange&)> apply_;
  std::function<void(bool)> on_state_;
  std::function<void(std::vector<Object>)> reload_;
  std::atomic<int64_t> full_reloads_{0};
  // A commit's outcome is unknown (the connection broke during it): the follower reloads every
  // object at its reconnect, since this server's own changes are not applied from the log.
  std::atomic<bool> in_doubt_{false};
  std::mutex epoch_mutex_;
  std::string epoch_;  // of the last load or reload; "" = unknown
  std::thread follower_;
  std::mutex stop_mutex_;
  std::condition_variable stop_cv_;
  bool stop_ = false;
  bool following_ = false;
};

}  // namespace reacq
