// The reacquisition engine: the one entry point of the server, the tools and the tests.
// Teach(frame, gesture, name) builds an object from one example; Detect(frame) finds every
// known object in a frame (multiple-view reasoning) and grows the models (augmentation).
// Thread-safe: any number of threads may call any method at once.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <shared_mutex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera/camera.h"
#include "core/common/status.h"
#include "core/engine/frame.h"
#include "core/engine/object_registry.h"
#include "core/engine/options.h"
#include "core/engine/track_manager.h"
#include "core/matching/index.h"
#include "core/model/model.h"
#include "core/reasoning/reasoning.h"
#include "core/store/object_store.h"

namespace reacq {


struct TeachOptions {
  // Add the gesture as a new view of the existing object `name` instead of creating one.
  bool add_view_to_existing = false;
};

struct TeachResult {
  int64_t object_id = 0;
  int64_t view_id = 0;
  std::string name;
  int num_keypoints = 0;  // in the new view
  int num_views = 0;
  // The gesture held too few keypoints for a model but enough corners to track: the object is
  // followed while its track holds and cannot be reacquired after a cut.
  bool trackable_only = false;
};

struct ViewAdded {
  int64_t object_id = 0;
  int64_t view_id = 0;
  int64_t replaced_view_id = 0;  // 0 when no view was replaced
  double scale_to_teach = 1.0;
  std::string reason;
  bool guided = false;  // the source detection came from guided matching
  Polygon region;       // the new view's (virtual) gesture, px
};

struct DetectResult {
  std::vector<Detection> detections;  // at most one per object, by confidence
  std::vector<ViewAdded> views_added;  // durable in the store when reported
  int num_frame_features = 0;
  double extract_ms = 0.0;
  double match_ms = 0.0;
  // Of match_ms: the index's search, its exact rematch of the shortlist, and the verification
  // (RANSAC and the checks) of the global candidates; the rest is guided matching and reasoning.
  double index_ms = 0.0;
  double rematch_ms = 0.0;
  double verify_ms = 0.0;
  int index_shortlisted = 0;  // views the index nominated
  int index_rematched = 0;    // of them, matched again by the exact rule
  int views_verified = 0;     // global candidate views handed to the Verifier
  double track_ms = 0.0;            // Lucas-Kanade predictions and failure tests
  bool reacquisition_skipped = false;  // reacquire_every_n: tracked only on this frame
  // The tracks that ended on this frame, each with the check or rule that ended it (TrackEnd).
  std::vector<TrackEnd> tracks_ended;
  // Each object's track state on this camera after the frame (TrackState): confirmed, coasting
  // or lost; objects without a track are not listed.
  std::map<int64_t, TrackState> track_states;
  // Detections of one object dropped because another object's more confident detection claimed
  // the same region (the exclusivity rule, ResolveOverlaps).
  int overlaps_resolved = 0;
};

struct ObjectSummary {
  int64_t id = 0;
  std::string name;
  int num_views = 0;
  int num_keypoints = 0;  // in the teach view
  int64_t created_ns = 0;
  std::optional<LastSeen> last_seen;
  std::optional<WorldEstimate> world;
  bool trackable_only = false;  // no view holds enough keypoints to be reacquired
};

class Reacquirer {
 public:
  // Validates `options`; loads every object from `store` when given (the engine then writes every
  // change through it; it does not own it and it must outlive the engine).
  static StatusOr<std::unique_ptr<Reacquirer>> Create(const EngineOptions& options,
                                                      ObjectStore* store = nullptr);
  ~Reacquirer();
  Reacquirer(const Reacquirer&) = delete;
  Reacquirer& operator=(const Reacquirer&) = delete;

  const EngineOptions& options() const { return options_; }

  // Errors: INVALID_ARGUMENT (empty image, bad polygon, NaN pose, empty name),
  // FAILED_PRECONDITION (too few keypoints, saying how many), ALREADY_EXISTS (duplicate name,
  // case-insensitive), NOT_FOUND (add_view_to_existing of an unknown name), store errors.
  StatusOr<TeachResult> Teach(const Frame& frame, const Polygon& gesture, const std::string& name,
                              const TeachOptions& teach_options = {});
  // Errors: INVALID_ARGUMENT (empty image, NaN pose, bad calibration).
  StatusOr<DetectResult> Detect(const Frame& frame);

  // Kept in the store (SaveCamera) when it changes, so that a restarted server and the other
  // servers of a fleet have it; store errors are returned and memory is left as it was.
  Status RegisterCamera(const std::string& camera_id, const CameraCalibration& calibration);
  // The calibration registered for `camera_id` (RegisterCamera, or a frame's), if any.
  std::optional<CameraCalibration> CameraCalibrationOf(const std::string& camera_id) const;
  std::vector<ObjectSummary> ListObjects() const;
  StatusOr<Object> GetObject(int64_t id) const;
  StatusOr<ObjectSummary> GetSummary(int64_t id) const;
  // Exact, then case-insensitive match; NOT_FOUND naming the closest known names otherwise.
  StatusOr<ObjectSummary> QueryByName(const std::string& name) const;
  Status RenameObject(int64_t id, const std::string& new_name);
  Status RemoveObject(int64_t id);
  int num_objects() const;
  int num_views() const;
  int64_t num_keypoints() const;  // over every view of every object

  // ---- Changes another server made to a shared store ------------------------------------------
  // Already durable there: they change memory and the index only, nothing is written to the
  // store. Idempotent (a change applied twice, or one this engine already holds, is a no-op).
  // Adds the object, or replaces the one of that id, keeping what it had in memory only.
  void ApplyExternalObject(Object object);
  // Adds `view` to the object (if it has no view of that id) and removes `replaced_view_id`
  // (0 = none). NOT_FOUND when the object is not known (the caller then loads it whole).
  Status ApplyExternalView(int64_t object_id, View view, int64_t replaced_view_id);
  Status ApplyExternalRemoveView(int64_t object_id, int64_t view_id);
  Status ApplyExternalRename(int64_t object_id, const std::string& new_name);
  // No-op when unknown.
  void ApplyExternalDelete(int64_t object_id);
  // A camera registered on another server (an invalid calibration is ignored).
  void ApplyExternalCamera(const std::string& camera_id, const CameraCalibration& calibration);

 private:
  explicit Reacquirer(const EngineOptions& options, ObjectStore* store);
  Status Load();

  EngineOptions options_;
  ObjectStore* store_;
  mutable std::shared_mutex mutex_;  // guards registry_ and cameras_
  ObjectRegistry registry_;
  std::map<std::string, CameraCalibration> cameras_;
  // Per-camera state (tracks, seeds, keyframes). Lock order: a camera's state, then mutex_.
  TrackManager tracks_;
  // What each camera's last frame reported (the incumbents of ResolveOverlaps).
  std::mutex reported_mutex_;
  std::map<std::string, std::vector<ReportedRegion>> last_reported_;
};

}  // namespace reacq
