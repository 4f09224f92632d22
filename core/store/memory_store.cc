#include <algorithm>

#include "core/store/object_store.h"

namespace reacq {
namespace {

template <typename Vec>
auto FindId(Vec& objects, int64_t id) {
  return std::find_if(objects.begin(), objects.end(), [id](const auto& e) { return e.id == id; });
}

// The stored object with its newer last-seen fields applied.
template <typename EntryT>
StatusOr<Object> Materialise(const EntryT& e) {
  StatusOr<Object> o = DeserializeObject(e.bytes);
  if (!o.ok()) return o.status();
  if (e.last_seen) o->last_seen = e.last_seen;
  if (e.world) o->world = e.world;
  return o;
}

}  // namespace

StatusOr<std::vector<Object>> MemoryObjectStore::LoadAll() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<Object> out;
  for (const auto& e : objects_) {
    StatusOr<Object> o = Materialise(e);
    if (!o.ok()) return o.status();
    out.push_back(std::move(*o));
  }
  std::sort(out.begin(), out.end(), [](const Object& a, const Object& b) { return a.id < b.id; });
  return out;
}

Status MemoryObjectStore::InsertObject(const Object& object) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (FindId(objects_, object.id) != objects_.end()) {
    return AlreadyExists("object id " + std::to_string(object.id) + " already stored");
  }
  Entry e;
  e.id = object.id;
  e.bytes = SerializeObject(object);
  objects_.push_back(std::move(e));
  next_object_id_ = std::max(next_object_id_, object.id + 1);
  return Status::Ok();
}

namespace {

template <typename Vec, typename Fn>
Status Modify(Vec& objects, int64_t id, Fn fn) {
  auto it = FindId(objects, id);
  if (it == objects.end()) return NotFound("object " + std::to_string(id) + " is not stored");
  StatusOr<Object> o = Materialise(*it);
  if (!o.ok()) return o.status();
  REACQ_RETURN_IF_ERROR(fn(*o));
  it->bytes = SerializeObject(*o);
  it->last_seen.reset();  // now in the bytes
  it->world.reset();
  return Status::Ok();
}

}  // namespace

Status MemoryObjectStore::InsertView(int64_t object_id, const View& view) {
  std::lock_guard<std::mutex> lock(mutex_);
  return Modify(objects_, object_id, [&](Object& o) {
    o.views.push_back(view);
    o.next_view_id = std::max(o.next_view_id, view.id + 1);
    return Status::Ok();
  });
}

Status MemoryObjectStore::DeleteView(int64_t object_id, int64_t view_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  return Modify(objects_, object_id, [&](Object& o) {
    auto it = std::find_if(o.views.begin(), o.views.end(),
                           [&](const View& v) { return v.id == view_id; });
    if (it == o.views.end()) return NotFound("view " + std::to_string(view_id) + " is not stored");
    o.views.erase(it);
    return Status::Ok();
  });
}

Status MemoryObjectStore::ReplaceView(int64_t object_id, const View& view,
                                      int64_t replaced_view_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  // Modify writes the object back only when the function succeeded: both steps or neither.
  return Modify(objects_, object_id, [&](Object& o) {
    auto it = std::find_if(o.views.begin(), o.views.end(),
                           [&](const View& v) { return v.id == replaced_view_id; });
    if (it == o.views.end()) {
      return NotFound("view " + std::to_string(replaced_view_id) + " is not stored");
    }
    o.views.erase(it);
    o.views.push_back(view);
    o.next_view_id = std::max(o.next_view_id, view.id + 1);
    return Status::Ok();
  });
}

StatusOr<int64_t> MemoryObjectStore::NextObjectId() {
  std::lock_guard<std::mutex> lock(mutex_);
  return next_object_id_;
}

Status MemoryObjectStore::DeleteObject(int64_t object_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = FindId(objects_, object_id);
  if (it == objects_.end()) return NotFound("object " + std::to_string(object_id) + " is not stored");
  objects_.erase(it);
  return Status::Ok();
}

Status MemoryObjectStore::RenameObject(int64_t object_id, const std::string& new_name) {
  std::lock_guard<std::mutex> lock(mutex_);
  return Modify(objects_, object_id, [&](Object& o) {
    o.name = new_name;
    return Status::Ok();
  });
}

Status ObjectStore::ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id) {
  REACQ_RETURN_IF_ERROR(InsertView(object_id, view));
  return DeleteView(object_id, replaced_view_id);
}

Status ObjectStore::AddGrownView(int64_t object_id, const View& view, const View* replaced) {
  return replaced != nullptr ? ReplaceView(object_id, view, replaced->id)
                             : InsertView(object_id, view);
}

Status ObjectStore::RecordSightings(const std::vector<LastSeenUpdate>& updates) {
  return UpdateLastSeenBatch(updates);
}

StatusOr<std::optional<Object>> ObjectStore::LoadObject(int64_t object_id) {
  StatusOr<std::vector<Object>> all = LoadAll();
  if (!all.ok()) return all.status();
  for (Object& o : *all) {
    if (o.id == object_id) return std::optional<Object>(std::move(o));
  }
  return std::optional<Object>();
}

Status ObjectStore::SaveCamera(const std::string&, const CameraCalibration&) {
  return Status::Ok();
}

StatusOr<std::vector<CameraRecord>> ObjectStore::LoadCameras() {
  return std::vector<CameraRecord>{};
}

Status MemoryObjectStore::SaveCamera(const std::string& camera_id,
                                     const CameraCalibration& calibration) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (CameraRecord& c : cameras_) {
    if (c.camera_id == camera_id) {
      c.calibration = calibration;
      return Status::Ok();
    }
  }
  cameras_.push_back({camera_id, calibration});
  return Status::Ok();
}

StatusOr<std::vector<CameraRecord>> MemoryObjectStore::LoadCameras() {
  std::lock_guard<std::mutex> lock(mutex_);
  return cameras_;
}

Status ObjectStore::UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& updates,
                                        std::vector<int64_t>* not_found) {
  for (const LastSeenUpdate& u : updates) {
    Status s = UpdateLastSeen(u.object_id, u.last_seen, u.world);
    if (s.code() == StatusCode::kNotFound) {
      if (not_found) not_found->push_back(u.object_id);
      continue;
    }
    REACQ_RETURN_IF_ERROR(s);
  }
  return Status::Ok();
}

Status MemoryObjectStore::UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                                         const std::optional<WorldEstimate>& world) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = FindId(objects_, object_id);
  if (it == objects_.end()) {
    return NotFound("object " + std::to_string(object_id) + " is not stored");
  }
  it->last_seen = last_seen;
  if (world) it->world = world;
  return Status::Ok();
}

}  // namespace reacq
