#include "core/store/write_behind.h"

#include <spdlog/spdlog.h>

#include <utility>

namespace reacq {
namespace {

// Rolled-back views remembered for a later replacement of them; beyond this the oldest go (a
// replacement that then fails is rolled back in turn: memory still follows the store).
constexpr size_t kMaxLostRemembered = 4096;

}  // namespace

WriteBehindStore::WriteBehindStore(ObjectStore* store, size_t view_capacity)
    : store_(store), view_capacity_(view_capacity == 0 ? 1 : view_capacity) {
  writer_ = std::thread([this] { Run(); });
  rollbacker_ = std::thread([this] { RunRollbacks(); });
}

WriteBehindStore::~WriteBehindStore() { Stop(); }

void WriteBehindStore::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  work_cv_.notify_all();
  if (writer_.joinable()) writer_.join();          // the writer empties the queue before it returns
  if (rollbacker_.joinable()) rollbacker_.join();  // then its rollbacks are made
}

void WriteBehindStore::SetRollback(Rollback rollback) {
  std::lock_guard<std::mutex> lock(mutex_);
  rollback_ = std::move(rollback);
}

void WriteBehindStore::Flush() {
  std::unique_lock<std::mutex> lock(mutex_);
  const int64_t target = enqueued_;
  done_cv_.wait(lock, [&] { return committed_ >= target; });
}

WriteBehindStore::Stats WriteBehindStore::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  Stats s = stats_;
  s.queued_views = static_cast<int64_t>(views_.size());
  s.queued_sightings = static_cast<int64_t>(sightings_.size());
  return s;
}

Status WriteBehindStore::AddGrownView(int64_t object_id, const View& view, const View* replaced) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return FailedPrecondition("the store's writer has stopped (shutting down)");
    if (views_.size() >= view_capacity_) {
      ++stats_.dropped_views;
      return ResourceExhausted("the database is behind: " + std::to_string(views_.size()) +
                               " grown views wait for their commit; this one is not added");
    }
    GrownView g;
    g.object_id = object_id;
    g.view = view;
    if (replaced != nullptr) g.replaced = *replaced;
    views_.push_back(std::move(g));
    ++enqueued_;
  }
  work_cv_.notify_one();
  return Status::Ok();
}

Status WriteBehindStore::RecordSightings(const std::vector<LastSeenUpdate>& updates) {
  if (updates.empty()) return Status::Ok();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return FailedPrecondition("the store's writer has stopped (shutting down)");
    for (const LastSeenUpdate& u : updates) {
      auto [it, inserted] = sightings_.try_emplace(u.object_id, u);
      if (!inserted && u.last_seen.timestamp_ns >= it->second.last_seen.timestamp_ns) {
        // The newer record wins; a world estimate stands until a newer one replaces it.
        std::optional<WorldEstimate> world = u.world ? u.world : it->second.world;
        it->second = u;
        it->second.world = std::move(world);
      }
    }
    ++enqueued_;
  }
  work_cv_.notify_one();
  return Status::Ok();
}

void WriteBehindStore::Run() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    work_cv_.wait(lock, [&] { return stop_ || !views_.empty() || !sightings_.empty(); });
    if (views_.empty() && sightings_.empty()) {
      if (stop_) {
        writer_done_ = true;
        rollback_cv_.notify_one();
        return;
      }
      continue;
    }
    std::deque<GrownView> views = std::move(views_);
    std::map<int64_t, LastSeenUpdate> sightings = std::move(sightings_);
    views_.clear();
    sightings_.clear();
    const int64_t taken = enqueued_;
    lock.unlock();
    std::vector<GrownView> lost = Commit(std::move(views), std::move(sightings));
    lock.lock();
    committed_ = taken;
    done_cv_.notify_all();
    // On a thread of their own: a rollback takes the engine's lock, which a Teach waiting in
    // Flush for this writer's next pass may hold.
    if (!lost.empty()) {
      for (GrownView& g : lost) rollbacks_.push_back(std::move(g));
      rollback_cv_.notify_one();
    }
  }
}

void WriteBehindStore::RunRollbacks() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    rollback_cv_.wait(lock, [&] { return writer_done_ || !rollbacks_.empty(); });
    if (rollbacks_.empty()) return;  // and the writer is done
    std::deque<GrownView> lost = std::move(rollbacks_);
    rollbacks_.clear();
    Rollback rollback = rollback_;
    lock.unlock();
    if (rollback) {
      for (const GrownView& g : lost) rollback(g.object_id, g.view.id, g.replaced);
    }
    lock.lock();
  }
}

std::vector<WriteBehindStore::GrownView> WriteBehindStore::Commit(
    std::deque<GrownView> views, std::map<int64_t, LastSeenUpdate> sightings) {
  std::vector<GrownView> lost;
  int64_t views_ok = 0, failed = 0;
  for (GrownView& g : views) {
    const bool replaced_lost = g.replaced && lost_.count({g.object_id, g.replaced->id}) > 0;
    Status s = g.replaced && !replaced_lost
                   ? store_->ReplaceView(g.object_id, g.view, g.replaced->id)
                   : store_->InsertView(g.object_id, g.view);
    if (s.ok()) {
      ++views_ok;
      continue;
    }
    ++failed;
    if (s.code() == StatusCode::kNotFound) {
      spdlog::debug("store: grown view {} of object {} not saved: {}", g.view.id, g.object_id,
                    s.ToString());
    } else {
      spdlog::warn("store: grown view {} of object {} not saved, taken back: {}", g.view.id,
                   g.object_id, s.ToString());
    }
    if (lost_.size() >= kMaxLostRemembered) lost_.erase(lost_.begin());
    lost_.insert({g.object_id, g.view.id});
    if (replaced_lost) g.replaced.reset();  // memory had it, the store never did
    lost.push_back(std::move(g));
  }
  int64_t seen_ok = 0;
  if (!sightings.empty()) {
    std::vector<LastSeenUpdate> batch;
    batch.reserve(sightings.size());
    for (auto& [id, u] : sightings) batch.push_back(std::move(u));
    Status s = store_->UpdateLastSeenBatch(batch);
    if (s.ok()) {
      seen_ok = static_cast<int64_t>(batch.size());
    } else {
      ++failed;
      spdlog::warn("store: last-seen of {} object(s) not saved: {}", batch.size(), s.ToString());
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.views_committed += views_ok;
  stats_.sightings_committed += seen_ok;
  stats_.failed += failed;
  if (views_ok + seen_ok > 0) ++stats_.batches;
  return lost;
}

StatusOr<std::vector<Object>> WriteBehindStore::LoadAll() {
  Flush();
  return store_->LoadAll();
}
StatusOr<std::optional<Object>> WriteBehindStore::LoadObject(int64_t object_id) {
  Flush();
  return store_->LoadObject(object_id);
}
StatusOr<int64_t> WriteBehindStore::NewObjectId(int64_t proposed) {
  return store_->NewObjectId(proposed);  // ids come from a sequence: no order with the queue
}
Status WriteBehindStore::InsertObject(const Object& object) {
  Flush();
  return store_->InsertObject(object);
}
Status WriteBehindStore::InsertView(int64_t object_id, const View& view) {
  Flush();
  return store_->InsertView(object_id, view);
}
Status WriteBehindStore::DeleteView(int64_t object_id, int64_t view_id) {
  Flush();
  return store_->DeleteView(object_id, view_id);
}
Status WriteBehindStore::ReplaceView(int64_t object_id, const View& view,
                                     int64_t replaced_view_id) {
  Flush();
  return store_->ReplaceView(object_id, view, replaced_view_id);
}
StatusOr<int64_t> WriteBehindStore::NextObjectId() { return store_->NextObjectId(); }
Status WriteBehindStore::DeleteObject(int64_t object_id) {
  Flush();
  return store_->DeleteObject(object_id);
}
Status WriteBehindStore::RenameObject(int64_t object_id, const std::string& new_name) {
  Flush();
  return store_->RenameObject(object_id, new_name);
}
Status WriteBehindStore::UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                                        const std::optional<WorldEstimate>& world) {
  Flush();
  return store_->UpdateLastSeen(object_id, last_seen, world);
}
Status WriteBehindStore::UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                                             std::vector<int64_t>* not_found) {
  Flush();
  return store_->UpdateLastSeenBatch(updates, not_found);
}

Status WriteBehindStore::SaveCamera(const std::string& camera_id,
                                    const CameraCalibration& calibration) {
  Flush();
  return store_->SaveCamera(camera_id, calibration);
}
StatusOr<std::vector<CameraRecord>> WriteBehindStore::LoadCameras() {
  return store_->LoadCameras();
}

}  // namespace reacq
