// The SQLite implementation of the engine's ObjectStore: one database file holds every object,
// every view and each object's last-seen record: objects and last-seen records as columns and
// little-endian blobs (inspectable with the sqlite3 shell), views as core/model's SerializeView
// blob, the PostgreSQL store's format (server/store/view_blob.h).
//
// Durability: journal_mode=WAL with synchronous=FULL, so every call's transaction is on disk
// (the WAL fsynced) before the call returns OK; a crash or kill -9 loses nothing that was
// acknowledged. (synchronous=NORMAL would survive a process crash but not a power loss.)
//
// Versioning: the schema_version table holds kSchemaVersion. A schema-1 file (views as 23
// columns, reacq-server up to 2026-12) is migrated when opened: copied first to
// "<path>.schema1.bak" (VACUUM INTO), then rewritten in one transaction, so that a failure or a
// crash leaves it at schema 1. Opening a file of any other version fails with
// FAILED_PRECONDITION naming both versions, never touching the file.
//
// One process at a time: Open takes an exclusive advisory lock (flock) on "<path>.lock" so that
// two servers never serve diverging copies of one database (UNAVAILABLE when it is held).
// Thread-safe: calls are serialised on one connection.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/model/model.h"
#include "core/store/object_store.h"

struct sqlite3;

namespace reacq {

struct SqliteStoreOptions {
  // Create the file (and its parent directories) when missing; else NOT_FOUND.
  bool create_if_missing = true;
  // FULL (default): each transaction is fsynced before the call returns. false = NORMAL.
  bool synchronous_full = true;
  // How long a call waits for a lock held by another connection (e.g. a sqlite3 shell), ms.
  int busy_timeout_ms = 5000;
  // Take the "<path>.lock" advisory lock (off only for tests that open a file twice).
  bool exclusive_process_lock = true;
};

class SqliteObjectStore : public ObjectStore {
 public:
  static constexpr int kSchemaVersion = 2;

  // Opens or creates the database at `path`. Errors: NOT_FOUND (missing, create_if_missing off),
  // FAILED_PRECONDITION (another schema version, or a file that is not a Reacq database),
  // UNAVAILABLE (locked by another process, or cannot be opened), DATA_LOSS (corrupt file).
  static StatusOr<std::unique_ptr<SqliteObjectStore>> Open(const std::string& path,
                                                           const SqliteStoreOptions& options = {});
  ~SqliteObjectStore() override;
  SqliteObjectStore(const SqliteObjectStore&) = delete;
  SqliteObjectStore& operator=(const SqliteObjectStore&) = delete;

  StatusOr<std::vector<Object>> LoadAll() override;
  Status InsertObject(const Object& object) override;
  Status InsertView(int64_t object_id, const View& view) override;
  Status DeleteView(int64_t object_id, int64_t view_id) override;
  // One transaction: after a crash either the new view is stored and the old one gone, or
  // neither.
  Status ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id) override;
  // From the object_id_counter table: deleting the newest object does not free its id.
  StatusOr<int64_t> NextObjectId() override;
  Status DeleteObject(int64_t object_id) override;
  Status SaveCamera(const std::string& camera_id, const CameraCalibration& calibration) override;
  StatusOr<std::vector<CameraRecord>> LoadCameras() override;
  Status RenameObject(int64_t object_id, const std::string& new_name) override;
  Status UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                        const std::optional<WorldEstimate>& world) override;
  Status UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                             std::vector<int64_t>* not_found = nullptr) override;

  const std::string& path() const { return path_; }
  // The journal mode SQLite reports ("wal").
  StatusOr<std::string> JournalMode();
  // The value of a PRAGMA ("synchronous" is "2" for FULL), for tests and diagnostics.
  StatusOr<std::string> Pragma(const std::string& name);

 private:
  SqliteObjectStore(std::string path, sqlite3* db, int lock_fd);
  Status InitSchema(bool create_if_missing);
  Status MigrateFromSchema1();
  // The *Locked helpers run inside a transaction with mutex_ held.
  Status InsertViewLocked(int64_t object_id, const View& view);
  Status CheckObjectExistsLocked(int64_t object_id);
  Status DeleteViewLocked(int64_t object_id, int64_t view_id);
  Status UpsertLastSeenLocked(int64_t object_id, const LastSeen& seen);
  Status UpdateWorldLocked(int64_t object_id, const WorldEstimate& world);

  const std::string path_;
  sqlite3* db_;
  int lock_fd_;  // -1 without the process lock
  std::mutex mutex_;
};

// $XDG_DATA_HOME/reacq/objects.db, else $HOME/.local/share/reacq/objects.db, else
// ./reacq-objects.db when neither variable is set.
std::string DefaultDatabasePath();

}  // namespace reacq
