// The persistence interface the engine writes through. Implementations (SQLite and PostgreSQL in
// server/store/) must make each call durable before returning OK: the engine acknowledges a
// Teach, a rename or a delete only after the store said OK. Detect's own writes (a grown view,
// last-seen) go through AddGrownView and RecordSightings, which a write-behind store
// (write_behind.h, what reacq-server uses) commits off the engine's lock, after the fact.
#pragma once

#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/camera/camera.h"
#include "core/common/status.h"
#include "core/model/model.h"

namespace reacq {

struct LastSeenUpdate {
  int64_t object_id = 0;
  LastSeen last_seen;
  std::optional<WorldEstimate> world;  // unset: the previous estimate stands
};

struct CameraRecord {
  std::string camera_id;
  CameraCalibration calibration;
};

class ObjectStore {
 public:
  virtual ~ObjectStore() = default;

  // Every stored object with all its views, ordered by id.
  virtual StatusOr<std::vector<Object>> LoadAll() = 0;
  // One object as stored (nullopt when it is not). The default filters LoadAll.
  virtual StatusOr<std::optional<Object>> LoadObject(int64_t object_id);
  // The id for a new object. `proposed` is the engine's next id (one past the largest it holds);
  // the default returns it. A store shared by several servers hands out ids from its own sequence
  // so that two servers never give one id to two objects, and no id is reused.
  virtual StatusOr<int64_t> NewObjectId(int64_t proposed) { return proposed; }
  // A new object with its views; ALREADY_EXISTS for a duplicate id or name.
  virtual Status InsertObject(const Object& object) = 0;
  virtual Status InsertView(int64_t object_id, const View& view) = 0;
  virtual Status DeleteView(int64_t object_id, int64_t view_id) = 0;
  // Adds `view` and removes `replaced_view_id` (augmentation with the model full). Stores must
  // make it one transaction: after a crash either both happened or neither did. The default is
  // InsertView then DeleteView, which is NOT atomic; every real store overrides it.
  virtual Status ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id);
  // The smallest object id never handed out (ids of deleted objects included), so that a
  // restarted engine does not reuse the id of a deleted object a client may still hold; 1 for
  // an empty store. The default, for stores without a counter, is 1 (the engine then uses
  // max(stored id) + 1).
  virtual StatusOr<int64_t> NextObjectId() { return int64_t{1}; }
  virtual Status DeleteObject(int64_t object_id) = 0;
  virtual Status RenameObject(int64_t object_id, const std::string& new_name) = 0;
  virtual Status UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                                const std::optional<WorldEstimate>& world) = 0;
  // The last-seen records of one frame's detections, made durable together (one commit, one
  // sync, where the store allows it). Objects that are not stored are skipped; their ids are
  // appended to `not_found` when given. The default applies UpdateLastSeen to each.
  virtual Status UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                                     std::vector<int64_t>* not_found = nullptr);

  // Detect's own writes: a view grown by augmentation (replacing `replaced` when given, which the
  // engine has just taken out of the object) and one frame's last-seen records. A write-behind
  // store (WriteBehindStore) queues them and returns at once, so that no commit is made under the
  // engine's lock; the defaults write them here and now (ReplaceView or InsertView, and
  // UpdateLastSeenBatch).
  virtual Status AddGrownView(int64_t object_id, const View& view, const View* replaced);
  virtual Status RecordSightings(const std::vector<LastSeenUpdate>& updates);

  // Camera calibrations (RegisterCamera, or a frame's that changed), kept so that a restarted
  // server, and every server of a fleet, have them. Saving replaces the camera's calibration.
  // The defaults keep none (a store without cameras: they live in memory only).
  virtual Status SaveCamera(const std::string& camera_id, const CameraCalibration& calibration);
  virtual StatusOr<std::vector<CameraRecord>> LoadCameras();

  // True for a store that other servers write too (PostgreSQL): a grown view's id and the
  // per-object view cap are then decided by the store against their writes.
  virtual bool SharedWithOtherServers() const { return false; }
};

// A store in memory (serialised bytes, so that round trips are exercised): for tests and for
// running without persistence.
class MemoryObjectStore : public ObjectStore {
 public:
  StatusOr<std::vector<Object>> LoadAll() override;
  Status InsertObject(const Object& object) override;
  Status InsertView(int64_t object_id, const View& view) override;
  Status DeleteView(int64_t object_id, int64_t view_id) override;
  // Atomic: under one lock, on a copy of the object that replaces it only when both steps
  // succeeded.
  Status ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id) override;
  StatusOr<int64_t> NextObjectId() override;
  Status DeleteObject(int64_t object_id) override;
  Status RenameObject(int64_t object_id, const std::string& new_name) override;
  Status UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                        const std::optional<WorldEstimate>& world) override;
  Status SaveCamera(const std::string& camera_id, const CameraCalibration& calibration) override;
  StatusOr<std::vector<CameraRecord>> LoadCameras() override;

 private:
  std::mutex mutex_;
  std::vector<CameraRecord> cameras_;
  int64_t next_object_id_ = 1;                            // ids below were handed out
  // An object as stored: serialised, except where it was last seen, which changes on every
  // detection and is kept beside it (re-serialising every view for it cost a frame with 35
  // objects in view of 10 views each about 4% of its Detect time).
  struct Entry {
    int64_t id = 0;
    std::string bytes;
    std::optional<LastSeen> last_seen;     // newer than the one in `bytes` when set
    std::optional<WorldEstimate> world;    // likewise
  };
  std::vector<Entry> objects_;
};

}  // namespace reacq
