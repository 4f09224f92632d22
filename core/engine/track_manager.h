// Stages 1 and 6 of Detect: the track manager, which owns every camera's per-camera state (its
// short-term tracks, the seeds its last frame's verifications left, the objects it follows, the
// static-scene keyframes of the growth policy, the tracks' own scale changes).
//
// Which rule lives here: when a track starts (a verified detection seeds one on the camera's next
// frame when it follows within max_step_s; a first sight needs min_seed_confidence and
// min_seed_inliers), when it ends (the step limit, its failure test in core/tracking, another
// object's verified region, track_max_per_camera, the frame limit, the camera cap: each but the
// last reported as a TrackEnd on the Detect it happened in), what it reports (TRACKED, never a view nor last-seen), when reacquisition is skipped
// (reacquire_every_n), and a chain's identity (its best verification at the drift guards).
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "core/camera/camera.h"
#include "core/engine/frame.h"
#include "core/engine/options.h"
#include "core/features/features.h"
#include "core/reasoning/reasoning.h"
#include "core/tracking/track.h"

namespace reacq {

// A track that ended on a frame, and why: the failure test's check that refused its prediction
// (kTrackChecks), or one of the manager's own rules: "step_limit" (the frame came more than
// track_max_step_s after the track's), "other_object" (its region is another object's verified
// detection), "max_per_camera" (a more confident track took its place), "frame_limit" (the
// camera's tracks held more than kMaxTrackFramesPerCamera frames), "object_removed".
struct TrackEnd {
  int64_t object_id = 0;
  std::string check;
  std::string reason;  // for logs
};

// The state of an object's track on one camera after a Detect, one per container that holds it
// (TrackManager::States):
//   confirmed: verified on this frame (CameraTracks::pending): its track starts, or restarts,
//              from this verification on the camera's next frame, unless that frame is a cut;
//   coasting:  reported from its track alone on this frame (CameraTracks::tracks, TRACKED),
//              while the failure test accepts it;
//   lost:      its track ended on this frame (CameraTracks::ended, with the check that ended it).
// There is no tentative state: a track starts only from a verification that passes the seed bar
// (min_seed_confidence and min_seed_inliers, or a chain followed within track_max_gap_s); a
// weaker first sight starts nothing, which is the tentative stage's role.
enum class TrackState { kConfirmed, kCoasting, kLost };
const char* TrackStateName(TrackState state);  // "confirmed", "coasting", "lost"

// The short-term tracks of one camera's objects, and what else the engine keeps per camera.
struct CameraTracks {
  std::mutex mutex;                 // held for a whole Detect of this camera's frame
  int64_t last_use = 0;             // TrackManager's use counter at the camera's last Open
  std::map<int64_t, Track> tracks;  // by object id
  int64_t frames = 0;
  // The verified detections of this camera's last frame, whose tracks are seeded only when the
  // camera's next frame follows within track_max_step_s (not a cut): seeding one per detected
  // object (corners, appearance, the frame's pyramid) cost as much as the reacquisition on a
  // frame showing dozens of known objects, wasted when the next frame is a cut.
  struct PendingSeed {
    Homography frame_from_teach;
    Polygon teach_gesture_undistorted;
    double confidence = 0.0;
    TrackIdentity identity;
    std::vector<RingPoint> ring;  // the track's ring on this frame, when it was tracked here
  };
  std::map<int64_t, PendingSeed> pending;  // by object id
  // Objects followed on this camera (tracked or pending), with the frame's timestamp and the
  // chain's identity: a weak detection soon after may renew the chain (min_seed_confidence).
  struct Followed {
    int64_t ns = 0;
    TrackIdentity identity;
    ImageMotion motion;  // where it was seen on this camera, and its image velocity
  };
  std::map<int64_t, Followed> followed;  // by object id
  TrackFrame pending_frame;              // built when the frame had tracks, else empty
  cv::Mat pending_image;                 // a copy of the frame, when pending_frame is empty
  int64_t pending_ns = 0;
  CameraCalibration pending_camera;
  // Earlier frames' keypoints, with where each object was verified in them, for the static-scene
  // drift guard (AugmentationOptions::new_view_static_keyframes; written and read by the growth
  // policy): oldest first, one frame every new_view_static_spacing_s that had a verified
  // detection, at most new_view_static_keyframes.
  struct Keyframe {
    int64_t ns = 0;
    FeatureSet features;
    std::map<int64_t, Polygon> verified;  // by object id
  };
  std::deque<Keyframe> keyframes;
  // Per object: the product of its track's own per-frame scale changes (the Lucas-Kanade or
  // CSRT motion alone, never a verified detection's) since its last view was added on this
  // camera, for TrackOptions::guided_augment_min_track_scale. By object id.
  std::map<int64_t, double> motion_scale;
  // The tracks that ended during the current Detect (cleared when it predicts). A Teach's own
  // ends (its track taking the place of a less confident one) are not kept: no Detect reports
  // them. Dropping a whole camera (track_max_cameras) or a frame above the working size reports
  // none either: the camera's state goes with it.
  std::vector<TrackEnd> ended;
  void ClearPending() {
    pending.clear();
    pending_frame = TrackFrame();
    pending_image.release();
  }
};

// What the tracks predict on a frame (stage 1).
struct TrackPredictions {
  TrackFrame current;  // this frame's pyramid, built when a track was carried to it
  std::map<int64_t, TrackPrediction> by_object;
  double ms = 0.0;
};

class TrackManager {
 public:
  explicit TrackManager(const EngineOptions& options);

  // A camera's state, held (locked) for one Detect or Teach: frames of one camera are taken in
  // turn. `state` is null when tracking is off, or when the frame is above the working size (its
  // tracks are then dropped: a cut for this camera).
  struct Session {
    std::shared_ptr<CameraTracks> ref;
    std::unique_lock<std::mutex> lock;
    CameraTracks* state = nullptr;
  };
  Session Open(const std::string& camera_id, const cv::Mat& image);

  // Teach: the object's track on the frame it was taught on (the user's gesture, confidence 1).
  void SeedTeach(const Frame& frame, const CameraCalibration& camera, int64_t object_id,
                 const Polygon& teach_gesture_undistorted, bool trackable_only);

  // Stage 1: the last frame's seeds become tracks when this frame follows closely; each track is
  // predicted from its last frame to this one (ending those past the step limit), and its own
  // scale change accumulated.
  TrackPredictions Predict(CameraTracks& ct, const Frame& frame,
                           const CameraCalibration& camera) const;
  // After Update on the frame at `now_ns`: each object's track state (TrackState), by object id.
  // Tracks left alone on an older frame are not listed.
  static std::map<int64_t, TrackState> States(const CameraTracks& ct, int64_t now_ns);
  // reacquire_every_n: true when this frame is tracked only (counts the camera's frames).
  bool SkipReacquisition(CameraTracks& ct, const TrackPredictions& predictions) const;
  // The objects followed on this camera now (their views are matched first by the index).
  std::vector<int64_t> FollowedIds(const CameraTracks& ct, int64_t now_ns) const;

  // Stage 6. `verified` are this frame's reacquired detections (after the exclusivity rule),
  // `teach_gestures` each verified object's teach gesture. Reports each object that was not
  // reacquired from its track while the failure test accepts it (TRACKED; names left empty),
  // ends every other track, and leaves each verified detection as a seed for the next frame.
  std::vector<Detection> Update(CameraTracks& ct, const Frame& frame,
                                const CameraCalibration& camera,
                                const std::vector<Detection>& verified,
                                TrackPredictions& predictions,
                                const std::map<int64_t, Polygon>& teach_gestures) const;

  // The most distinct frames a camera's tracks may hold (LimitTrackFrames).
  static constexpr size_t kMaxTrackFramesPerCamera = 2;

 private:
  std::shared_ptr<CameraTracks> TracksFor(const std::string& camera_id);

  const EngineOptions& options_;
  std::mutex mutex_;  // guards the map, not the cameras' tracks
  std::map<std::string, std::shared_ptr<CameraTracks>> cameras_;
  int64_t uses_ = 0;  // TracksFor calls, for the least recently used camera
};

// Tracks keep a grey copy and a pyramid of their last frame: only frames within the engine's
// working size are tracked, so that this memory stays bounded (docs/MEMORY.md).
bool Trackable(const cv::Mat& image, const EngineOptions& options);

// Whether a verification carries the evidence the global drift guards ask of a new view.
bool PassesDriftGuards(double confidence, int inliers, const AugmentationOptions& guards);

}  // namespace reacq
