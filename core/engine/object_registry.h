// Stage 7 of Detect (with the growth policy), and what every other call reads: the object registry. The objects in memory,
// the shared descriptor index over all their views, the counters of the frame-gap guard, and the
// writes Detect makes to the store (a new view, the frame's last-seen records). Not thread-safe:
// the engine's mutex guards it (shared for reading, exclusive for a change).
//
// Which rule lives here: a view is added to memory and the index only after the store took it
// (one transaction for a replacement); a reacquired detection updates the object's last-seen
// record and, with a robot pose, its world estimate (bearing from the calibration); the frame gap
// counts the frames of the camera that gave the last view, else every Detect.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/camera/camera.h"
#include "core/engine/frame.h"
#include "core/matching/index.h"
#include "core/model/model.h"
#include "core/tracking/track.h"
#include "core/reasoning/reasoning.h"
#include "core/store/object_store.h"

namespace reacq {

class ObjectRegistry {
 public:
  // One object in memory, with the bookkeeping of its frame gap.
  struct Entry {
    Object object;
    int64_t last_view_counter = 0;  // detect_counter() when a view was last added
    // The camera whose frame gave the last view, and its frame count then: when that camera sees
    // the object again, the frame gap counts its frames only (other cameras' traffic is no sign
    // that this one moved); seen by another camera, or after a view from another server (none),
    // every frame counts.
    std::optional<std::string> last_view_camera;
    int64_t last_view_camera_frames = 0;
    int64_t last_view_camera_ns = 0;  // that frame's timestamp
  };
  using Entries = std::map<int64_t, std::unique_ptr<Entry>>;

  explicit ObjectRegistry(const IndexOptions& index_options);

  const Object* Find(int64_t id) const;
  Entry* FindEntry(int64_t id);
  Entries& entries() { return entries_; }
  const Entries& entries() const { return entries_; }
  DescriptorIndex& index() { return *index_; }
  const DescriptorIndex& index() const { return *index_; }

  int64_t next_object_id() const { return next_object_id_; }
  void ReserveObjectId(int64_t id) { next_object_id_ = std::max(next_object_id_, id + 1); }
  int64_t detect_counter() const { return detect_counter_; }

  // One Detect frame of `camera_id` (the frame-gap guard's clocks).
  void CountFrame(const std::string& camera_id);
  void MarkViewAdded(Entry* entry, const std::string& camera_id, int64_t ns);
  // The frame gap since the object's last view: on the camera that gave it, that camera's frames,
  // or the time since, counted in frames of kNominalFrameS, when that is more (a 2 Hz stream's
  // frame counts for 15: the gap guards were measured on 30 fps video, and a guard in frames
  // would otherwise ask 15 times longer of a robot's stream); on another camera, every Detect.
  int64_t FramesSinceLastView(const Entry& entry, const std::string& camera_id,
                              int64_t now_ns) const;

  // The detection's last-seen record (and world estimate, with a pose) in memory; the update to
  // write is appended to `updates` when there is a store. False when the model changed since the
  // detection was made (its view is no longer there): nothing is recorded.
  bool RecordSighting(Entry* entry, const Detection& detection, const Frame& frame,
                      const CameraCalibration& camera, std::vector<LastSeenUpdate>* updates);
  // Writes the frame's last-seen records in one commit (a failure is logged: memory keeps them).
  static void CommitSightings(ObjectStore* store, const std::vector<LastSeenUpdate>& updates);

  // Adds `view` to the object, replacing view `replace_view_index` when >= 1: in the store first
  // (when given), then memory and the index. False (logged) when the store refused it.
  bool AddView(ObjectStore* store, Entry* entry, View view, int replace_view_index,
               int64_t* replaced_view_id);

 private:
  Entries entries_;
  std::unique_ptr<DescriptorIndex> index_;
  int64_t next_object_id_ = 1;
  int64_t detect_counter_ = 0;
  std::map<std::string, int64_t> camera_frames_;  // Detect calls per camera
};

}  // namespace reacq
