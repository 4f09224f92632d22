#include "core/engine/object_registry.h"

#include <spdlog/spdlog.h>

#include <cmath>

#include "core/geometry/polygon.h"

namespace reacq {

ObjectRegistry::ObjectRegistry(const IndexOptions& index_options)
    : index_(std::make_unique<DescriptorIndex>(index_options)) {}

const Object* ObjectRegistry::Find(int64_t id) const {
  auto it = entries_.find(id);
  return it == entries_.end() ? nullptr : &it->second->object;
}

ObjectRegistry::Entry* ObjectRegistry::FindEntry(int64_t id) {
  auto it = entries_.find(id);
  return it == entries_.end() ? nullptr : it->second.get();
}

void ObjectRegistry::CountFrame(const std::string& camera_id) {
  ++detect_counter_;
  ++camera_frames_[camera_id];
}

void ObjectRegistry::MarkViewAdded(Entry* entry, const std::string& camera_id, int64_t ns) {
  entry->last_view_counter = detect_counter_;
  entry->last_view_camera = camera_id;
  entry->last_view_camera_ns = ns;
  const auto it = camera_frames_.find(camera_id);
  entry->last_view_camera_frames = it == camera_frames_.end() ? 0 : it->second;
}

int64_t ObjectRegistry::FramesSinceLastView(const Entry& entry, const std::string& camera_id,
                                            int64_t now_ns) const {
  if (entry.last_view_camera && camera_id == *entry.last_view_camera) {
    const auto it = camera_frames_.find(camera_id);
    const int64_t frames =
        (it == camera_frames_.end() ? 0 : it->second) - entry.last_view_camera_frames;
    // 1 ms of slack: frames 30 apart on a 30 fps clock are 1 s apart give or take a nanosecond.
    const double seconds = (now_ns - entry.last_view_camera_ns) * 1e-9 + 1e-3;
    const int64_t nominal =
        seconds > 0.0 ? static_cast<int64_t>(std::floor(seconds / kNominalFrameS)) : 0;
    return std::max(frames, nominal);
  }
  return detect_counter_ - entry.last_view_counter;
}

bool ObjectRegistry::RecordSighting(Entry* entry, const Detection& d, const Frame& frame,
                                    const CameraCalibration& camera,
                                    std::vector<LastSeenUpdate>* updates) {
  Object& o = entry->object;
  if (d.view_index < 0 || d.view_index >= static_cast<int>(o.views.size()) ||
      o.views[d.view_index].id != d.view_id) {
    return false;  // the model changed under us; skip this frame's bookkeeping for it
  }
  LastSeen seen;
  seen.timestamp_ns = frame.timestamp_ns;
  seen.camera_id = frame.camera_id;
  seen.polygon = d.polygon;
  seen.confidence = d.confidence;
  seen.view_id = d.view_id;
  seen.robot_pose = frame.robot_pose;
  std::optional<WorldEstimate> world;
  if (frame.robot_pose) {
    double bearing = 0.0;
    if (!camera.IsIdeal()) {
      const cv::Point2d c = UndistortPoint(camera, Centroid(d.polygon));
      bearing = -std::atan2(c.x - camera.cx, camera.fx);  // right of the axis = clockwise
    }
    world = WorldEstimate{frame.robot_pose->x_m, frame.robot_pose->y_m, frame.robot_pose->z_m,
                          frame.robot_pose->yaw_rad + bearing};
  }
  if (updates) updates->push_back({o.id, seen, world});
  o.last_seen = seen;
  if (world) o.world = world;
  return true;
}

void ObjectRegistry::CommitSightings(ObjectStore* store,
                                     const std::vector<LastSeenUpdate>& updates) {
  if (store == nullptr || updates.empty()) return;
  Status s = store->RecordSightings(updates);
  if (!s.ok()) {
    spdlog::warn("store: last-seen of {} object(s) not saved: {}", updates.size(), s.ToString());
  }
}

bool ObjectRegistry::AddView(ObjectStore* store, Entry* entry, View view, int replace_view_index,
                             int64_t* replaced_view_id) {
  Object& o = entry->object;
  const bool replacing = replace_view_index >= 1;
  const int64_t replaced = replacing ? o.views[replace_view_index].id : 0;
  if (store) {
    // One transaction for a replacement: memory changes only after the store said OK (or, for a
    // write-behind store, queued it: RESOURCE_EXHAUSTED when its queue is full).
    Status s = store->AddGrownView(o.id, view, replacing ? &o.views[replace_view_index] : nullptr);
    if (!s.ok()) {
      spdlog::warn("store: new view of object {} not saved, not added: {}", o.id, s.ToString());
      return false;
    }
  }
  if (replacing) {
    index_->RemoveView(o.id, replaced);
    o.views.erase(o.views.begin() + replace_view_index);
  }
  o.next_view_id = view.id + 1;
  index_->AddView(o.id, view.id, view.descriptors);
  o.views.push_back(std::move(view));
  if (replaced_view_id) *replaced_view_id = replaced;
  return true;
}

}  // namespace reacq
