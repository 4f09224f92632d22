// Detect's writes committed off the engine's lock (issue 31).
//
// Detect writes under the engine's exclusive lock: a grown view, and the last-seen records of
// each frame with a reacquisition. Made there, every such frame waited for a commit (an fsync in
// SQLite, a round trip and a WAL flush in PostgreSQL), and so did every other stream of the server.
// WriteBehindStore sits between the engine and its store: those two writes are queued and
// returned at once, and one writer thread commits them in order, in batches (all the last-seen
// records queued since its last pass in one commit, merged per object, the newest kept).
//
// What it guarantees:
//  - Order. Every other write (Teach, add-view, rename, delete) first waits for what is queued
//    before it, then goes straight to the store: a delete never overtakes a view of the object.
//  - Bounds. At most `view_capacity` views wait (16 in reacq-server); a view grown while they do is
//  refused
//    (RESOURCE_EXHAUSTED: the engine then does not add it, so memory and store agree) and
//    counted in stats().dropped_views. Last-seen records are merged per object: at most one per
//    object waits.
//  - Memory follows the store. A grown view whose commit fails is taken back from the engine
//    through the rollback callback (the view it replaced is restored), and counted in
//    stats().failed.
//  - Shutdown. Flush() and the destructor commit everything queued.
// With a store shared by other servers (PostgreSQL) the database decides a view's id and the
// object's view cap against the other servers' writes: a queued view can lose that race after
// the engine used it, and after other servers' changes were applied around it. reacq-server's
// rollback therefore reloads the object as stored (LoadObject), the database being the
// authority, instead of taking the view back by hand (measured: by hand, the fleet's
// concurrent-augmentation test diverged by a view).
// What it gives up: a grown view or a last-seen record reported by Detect but still queued when
// the process is killed is lost. Neither is a user's acknowledged write: those are synchronous.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include "core/store/object_store.h"

namespace reacq {

class WriteBehindStore final : public ObjectStore {
 public:
  // Views that may wait for their commit. A queued view and the one it replaces hold up to
  // max_view_keypoints (4000) keypoints each at ~450 B: 16 bound the queue at 58 MB in the worst
  // case, counted in the server's memory bound (docs/MEMORY.md); typical views (~50 KB) make
  // it under 2 MB. Grown views are rare (at most one per object every min_frame_gap frames).
  static constexpr size_t kDefaultViewCapacity = 16;

  // Takes a grown view back after its commit failed: remove `view_id` from object `object_id`
  // and, when set, restore `restore` (the view it replaced). Called on a thread of its own (not the
  // writer: it takes the engine's lock), with no lock of this store held.
  using Rollback =
      std::function<void(int64_t object_id, int64_t view_id, const std::optional<View>& restore)>;

  struct Stats {
    int64_t views_committed = 0;
    int64_t sightings_committed = 0;  // last-seen records, after merging
    int64_t batches = 0;              // writer passes that committed something
    int64_t dropped_views = 0;        // refused: the queue was full
    int64_t failed = 0;               // commits the store refused (views rolled back)
    int64_t queued_views = 0;         // waiting now
    int64_t queued_sightings = 0;     // waiting now
  };

  explicit WriteBehindStore(ObjectStore* store, size_t view_capacity = kDefaultViewCapacity);
  ~WriteBehindStore() override;  // Stop()
  WriteBehindStore(const WriteBehindStore&) = delete;
  WriteBehindStore& operator=(const WriteBehindStore&) = delete;

  void SetRollback(Rollback rollback);
  // Returns when everything queued before the call is committed (or failed).
  void Flush();
  // Commits what is queued, makes its rollbacks, and stops the writer: call while the engine the
  // rollback changes is still there. Writes queued after it are refused (FAILED_PRECONDITION).
  // Idempotent.
  void Stop();
  Stats stats() const;

  // Queued (see above).
  Status AddGrownView(int64_t object_id, const View& view, const View* replaced) override;
  Status RecordSightings(const std::vector<LastSeenUpdate>& updates) override;

  // After what is queued, on the store.
  StatusOr<std::vector<Object>> LoadAll() override;
  StatusOr<std::optional<Object>> LoadObject(int64_t object_id) override;
  StatusOr<int64_t> NewObjectId(int64_t proposed) override;
  Status InsertObject(const Object& object) override;
  Status InsertView(int64_t object_id, const View& view) override;
  Status DeleteView(int64_t object_id, int64_t view_id) override;
  Status ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id) override;
  StatusOr<int64_t> NextObjectId() override;
  Status DeleteObject(int64_t object_id) override;
  Status RenameObject(int64_t object_id, const std::string& new_name) override;
  Status UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                        const std::optional<WorldEstimate>& world) override;
  Status UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                             std::vector<int64_t>* not_found = nullptr) override;
  Status SaveCamera(const std::string& camera_id, const CameraCalibration& calibration) override;
  StatusOr<std::vector<CameraRecord>> LoadCameras() override;
  bool SharedWithOtherServers() const override { return store_->SharedWithOtherServers(); }

 private:
  struct GrownView {
    int64_t object_id = 0;
    View view;
    std::optional<View> replaced;
  };
  void Run();
  void RunRollbacks();
  // Commits one pass's views and sightings; returns the rollbacks to make.
  std::vector<GrownView> Commit(std::deque<GrownView> views,
                                std::map<int64_t, LastSeenUpdate> sightings);

  ObjectStore* const store_;
  const size_t view_capacity_;

  mutable std::mutex mutex_;
  std::condition_variable work_cv_;      // the writer waits here
  std::condition_variable done_cv_;      // Flush waits here
  std::condition_variable rollback_cv_;  // the rollback thread waits here
  std::deque<GrownView> rollbacks_;
  bool writer_done_ = false;
  std::deque<GrownView> views_;
  std::map<int64_t, LastSeenUpdate> sightings_;
  int64_t enqueued_ = 0;   // writes accepted so far
  int64_t committed_ = 0;  // of which the writer has finished with the first committed_
  bool stop_ = false;
  Rollback rollback_;
  Stats stats_;
  // Grown views whose commit failed: a later replacement of one of them has nothing to replace
  // in the store and is inserted instead. Writer thread only.
  std::set<std::pair<int64_t, int64_t>> lost_;
  std::thread writer_;
  std::thread rollbacker_;
};

}  // namespace reacq
