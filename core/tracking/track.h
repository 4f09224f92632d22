// Short-term tracking between reacquisitions (ALGORITHM.md "Between reacquisitions"): a track
// follows one object on consecutive frames of one camera with pyramidal Lucas-Kanade on corner
// points inside the object's region, a robust similarity (or affine/homography) update per frame,
// and a failure test (forward-backward error, inlier share, shape, appearance against the last
// verified view). It predicts; it never verifies: the engine reports a tracked region only while
// the failure test accepts it, and only a verified detection (re)seeds it.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera/camera.h"
#include "core/common/status.h"
#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"

namespace reacq {

struct TrackOptions {
  bool enabled = true;
  // Limits since the last verified detection (or the teach): whichever comes first ends the track.
  int max_frames = 150;
  double max_gap_s = 6.0;
  // A frame more than this after the track's last frame is a cut: the track ends (and a verified
  // detection seeds no track on a frame this much later). Frames 0.03 to 1 s apart (a robot's
  // 2-3 Hz included) are tracked across; what ends a track within that is evidence, not the
  // step (issue 30).
  double max_step_s = 1.0;
  // Cameras whose tracks are kept (each keeps a frame and its pyramid): past it, the least
  // recently seen camera's tracks are dropped, as after a cut there.
  int max_cameras = 64;
  // Tracks kept per camera (each costs a Lucas-Kanade or CSRT update per frame, and a CSRT model
  // holds 1.6-6.5 MB): past it a new track replaces the camera's least confident one, if that is
  // less confident than the new one's verification (a teach always gets its track).
  int max_per_camera = 32;
  // How a track predicts the region: "lk" (pyramidal Lucas-Kanade on corners inside the region,
  // forward-backward checked, robust similarity/affine/homography update), "csrt" (OpenCV's
  // discriminative correlation filter tracker on the region's box: translation and scale),
  // "kcf" (OpenCV's KCF: translation), or "auto": chosen per track at each seed, Lucas-Kanade on
  // a region holding at least twice min_points corners, CSRT on a smaller or plainer one
  // (AutoBackend, core/tracking/backend.cc).
  std::string method = "lk";
  // Lucas-Kanade: window side, px, and pyramid levels.
  int window_px = 21;
  int pyramid_levels = 3;
  // Corner points seeded inside the region (goodFeaturesToTrack), and the fewest that must
  // survive the forward-backward test for a prediction.
  int max_points = 120;
  int min_points = 8;
  // Corners are sought in the region shrunk about its centroid to this linear fraction: a
  // gesture's border holds background, which does not move with the object. 0.6 rather than
  // 0.8 (session 13): on a small receding car the border's corners (road, shadow) outvote the
  // car's in the per-frame motion and end the track (otb_car4, docs/TUNING.md, issue 10).
  double seed_inset = 0.6;
  double max_fb_error_px = 1.0;
  // Share of the surviving points the per-frame motion must explain (within 2 px).
  double min_inlier_fraction = 0.6;
  // Motion model of the per-frame update: "similarity", "affine" or "homography".
  std::string motion = "similarity";
  // Scale change allowed per frame of kNominalFrameS (symmetric: 1.15 = 15%): over a step of dt
  // the limit is max_step_scale^(dt / kNominalFrameS), at least one frame's.
  double max_step_scale = 1.15;
  // Normalised cross-correlation of the region, warped back to the teach frame, against the
  // appearance at the last verified detection, and (the same bar) against the region on the
  // track's previous frame.
  double min_ncc = 0.6;
  // Lucas-Kanade falls back to the two frames with their local contrast normalised (each pixel
  // minus the mean of a window of this side, over the window's standard deviation) when it fails
  // on the raw grey: a shadow or an exposure change across the object breaks brightness
  // constancy, which the normalised frames keep (0 = no fallback).
  int normalise_window_px = 15;
  // The appearance bridge: a prediction whose appearance no longer matches the last verified one
  // (NCC < min_ncc: a shadow, a turn) is still reported, for at most bridge_max_s since the
  // appearance last matched (0 = no bridge), while the change is photometric (a shadow, an
  // exposure change): the region's mean grey changed by 1.2x or more since the verification, or
  // its patch matches the verified one with both contrast-normalised (NCC >=
  // bridge_min_ncc_normalised). Raw Lucas-Kanade failing is not evidence (blur and occlusion
  // do that too). And while both
  //  - it matches the track's previous frame (NCC >= bridge_min_ncc_previous: a gradual change),
  //  - and the region moves apart from its surroundings: of the corners tracked in a ring around
  //    it for at least bridge_motion_frames frames (at least bridge_min_ring_points of them), at
  //    most bridge_max_ring_explained moved with the region (within 3 px) over the last
  //    bridge_motion_frames to twice that many frames. A region that slipped
  //    onto the background moves with it, and a still object on a still camera shows nothing
  //    either: neither is bridged.
  double bridge_max_s = 2.0;
  double bridge_min_ncc_previous = 0.8;
  double bridge_min_ncc_normalised = 0.9;
  int bridge_motion_frames = 10;
  double bridge_max_ring_explained = 0.25;
  int bridge_min_ring_points = 20;
  int ring_max_points = 100;
  // Confidence of a tracked result: the last verified confidence, halved every this many seconds.
  double confidence_half_life_s = 1.0;
  // Guided reacquisition near a track's prediction: search radius around each view feature's
  // predicted position, px, and the similarity bar (looser than s_min: the position is known).
  bool guided = true;
  double guided_radius_px = 12.0;
  double guided_min_similarity = 0.8;
  // Then once more near where the verified homography puts each view feature: a tight radius
  // and a looser bar, the classic guided-matching refinement (0 = no refinement).
  double guided_refine_radius_px = 4.0;
  double guided_refine_similarity = 0.7;
  // Distinctiveness among the frame features within the radius (1 = off).
  double guided_max_distance_ratio = 0.95;
  // A guided hypothesis confirms the prediction: its region must overlap the predicted one by
  // at least this IoU (convex hulls), else it is not taken as a verification.
  double guided_min_iou = 0.7;
  // Guided RANSAC reports a similarity/affine when it explains this fraction of the homography's
  // tight inliers (RansacOptions::simpler_model_fraction; a few inliers on a small object do not
  // pin down a perspective).
  double guided_simpler_model = 0.9;
  // Augmentation from a guided verification: a verified detection that agrees with an
  // independent prediction is two pieces of evidence, so its drift guards are these. A smaller
  // scale step (1.1) than the paper's 1.2 lets the model keep up with an object that changes
  // gradually out of reach of its views (otb_car4 F1 0.22 -> 0.94). Alone it drifted on a
  // static camera (otb_liquor 0.82 -> 0.59: views that learnt the scene behind a bottle at
  // rest); with AugmentationOptions::new_view_static_keyframes and guided_min_frame_gap it
  // does not (0.84; docs/TUNING.md, issue 10, session 13).
  double guided_h_min = 1.1;
  // ... and at least this many frames of the camera since the object's last view (when the
  // robot pose is unknown; AugmentationOptions::min_frame_gap for the global ones): guided views
  // grow from each other, so a chain of them cut a few frames apart while a close object moves
  // fast compounds the homographies' errors (otb_liquor: views every 5 frames at IoU 0.4).
  int guided_min_frame_gap = 30;
  // ... and the new view's region must agree this closely with the track's prediction (IoU):
  // a view inherits its region's error for good, so it is cut only where two estimates agree.
  double guided_augment_min_iou = 0.8;
  // ... and the track's own motion (the product of its per-frame scale changes, never a
  // verified detection's) must have changed the object's scale by at least this factor, either
  // way, since the object's last view on the camera: a guided homography that puts a car of
  // constant size 1.16x wider (tld_car, frames 415 and 507) is not a scale change (0 = no test).
  // 1.05, half the 1.1 step in log scale (session 13): tld_car's absent-frame FPs 6 -> 3 and
  // otb_liquor's off-truth guided view 1 -> 0, otb_car4 unchanged (docs/TUNING.md, issue 10).
  double guided_augment_min_track_scale = 1.05;
  int guided_min_inliers_for_new_view = 12;
  double guided_t_c_augment = 0.12;
  // A guided verification is sought only near the track's prediction, so its geometry confirms
  // the track rather than the object's identity: a track seeded by a chance detection of the
  // wrong object is "verified" there again and again (issue 11: 65 of 65 guided correspondences
  // of a graffiti wall on a face). The identity of a track is the best global (unguided)
  // verification of the object since the track began (the teach counts as one). A verified
  // detection with fewer than `min_seed_inliers` inliers or below `min_seed_confidence` starts no
  // track, unless the object was followed on this camera within max_gap_s (it renews that
  // track's chain); and a guided verification adds a view only when the track's identity passed
  // the global drift guards (AugmentationOptions' min_inliers_for_new_view and t_c_augment).
  // The defaults are the global drift guards' values (docs/TUNING.md, issue 11).
  double min_seed_confidence = 0.2;
  int min_seed_inliers = 20;
  bool guided_augment_needs_identity = true;
  // Full reacquisition (SIFT + matching) on every n-th frame of a camera while all of its
  // objects in view are tracked confidently; the frames between are tracked only. 1 = every frame.
  int reacquire_every_n = 1;
  // A teach whose gesture holds too few SIFT keypoints for a model still creates the object,
  // flagged trackable-only, when its region holds enough corners to track.
  bool allow_trackable_only = true;
  Status Check() const;
};

// The frame period the per-frame limits were measured at (30 fps video: max_step_scale).
inline constexpr double kNominalFrameS = 1.0 / 30.0;

// A track's step longer than this (3 frames of 30 fps video) is a long step: the robot's rate.
// A guided verification there may report a similarity or affine only where it leaves at most
// kGuidedLongStepMaxUnexplained of the homography's tight inliers unexplained, and a view cut on
// the guided route takes the geometry of the same view's global verification, when there is
// one. Over a long step the object's view changes as much as over many video frames, and the
// guided estimate, sought near the prediction, carries the prediction's error: without the two
// rules a 45-degree turn at 2 Hz drifted to 19.7 px (ApproachTest's turn; 2.1 px with them).
// Video-rate streams keep the behaviour measured and tuned at stride 1: with the two rules at
// every step, otb_liquor fell from F1 0.836 to 0.684 and otb_car4 from 0.989 to 0.898 there
// (docs/TUNING-LOG.md, session 19).
inline constexpr double kGuidedLongStepS = 0.1;
inline constexpr int kGuidedLongStepMaxUnexplained = 5;

// The region's image motion, per second, as last observed (ObserveMotion): the constant-velocity
// prior of a track's next step.
struct ImageMotion {
  bool known = false;
  cv::Point2d centre;             // the region's centroid at `ns`, observed px
  double size = 0.0;              // its linear size there, px
  int64_t ns = 0;
  cv::Point2d velocity_px_s;      // centroid velocity
  double log_scale_per_s = 0.0;   // d(ln size)/dt
  bool has_velocity = false;
};
// Updates `m` with the region seen at `ns` (centroid and linear size): the velocity is the
// displacement since the last observation over the time between, averaged with the previous
// estimate (kMotionSmoothing). Observations more than max_step_s apart restart it.
void ObserveMotion(ImageMotion* m, const cv::Point2d& centre, double size, int64_t ns,
                   const TrackOptions& options);
// Where the prior puts `points` (observed px, seen with the region at m.centre) `dt_s` later.
std::vector<cv::Point2f> PredictPoints(const ImageMotion& m, const std::vector<cv::Point2f>& points,
                                       double dt_s);

// A grey frame's Lucas-Kanade pyramid, built once per frame and shared by every track of the
// camera.
struct TrackFrame {
  std::vector<cv::Mat> pyramid;
  cv::Mat grey;
  cv::Mat image;  // the frame as given (BGR or grey), for the csrt backend
  int64_t timestamp_ns = 0;
  bool empty() const { return grey.empty(); }
};
TrackFrame MakeTrackFrame(const cv::Mat& image, int64_t timestamp_ns, const TrackOptions& options);
// The floor of the local standard deviation in NormaliseLocalContrast, grey levels: flat regions
// stay flat instead of amplifying sensor noise.
inline constexpr double kNormaliseMinStdDev = 4.0;
// Local contrast normalisation of an 8-bit grey frame (TrackOptions::normalise_window_px), 8-bit:
// 128 + 40 x (grey - local mean) / max(local standard deviation, kNormaliseMinStdDev).
cv::Mat NormaliseLocalContrast(const cv::Mat& grey, int window_px);

// The appearance of a region, warped to a canonical patch of the teach frame's gesture box.
struct AppearancePatch {
  cv::Mat patch;  // CV_32F, blurred
  cv::Mat mask;   // CV_8U, the gesture inside the patch
  bool empty() const { return patch.empty(); }
};

struct BoxTracker;  // the csrt backend's state

// True when this build has the csrt backend.
bool HaveCsrtBackend();

// What a track knows of its object's identity: its best global (unguided) verification since the
// track began (TrackOptions::guided_augment_needs_identity).
struct TrackIdentity {
  double confidence = 0.0;
  int inliers = 0;
};

// A corner tracked around a track's region (TrackOptions::bridge_max_s).
struct RingPoint {
  cv::Point2f at;  // observed px, in the track's last frame
  // Where it would be in the teach view had it moved with the region since its anchor frame:
  // two anchors, each re-set every 2 x bridge_motion_frames frames, bridge_motion_frames apart.
  std::array<cv::Point2d, 2> teach;
  int age = 0;  // frames tracked
};

struct Track {
  int64_t object_id = 0;
  std::shared_ptr<BoxTracker> box;  // csrt: the tracker (its state advances with each frame)
  // Teach-view undistorted px -> this camera's undistorted px, as of the last frame.
  Homography frame_from_teach = Homography::eye();
  Polygon teach_gesture_undistorted;  // the object's teach gesture (teach-view undistorted px)
  TrackFrame frame;                   // the last frame the track was updated on
  std::vector<cv::Point2f> points;    // tracked corners, observed px, in that frame
  AppearancePatch appearance;         // at the last verified detection
  AppearancePatch previous_appearance;  // on the track's last frame
  std::vector<RingPoint> ring;        // corners around the region (the appearance bridge)
  int64_t appearance_ok_ns = 0;       // the last frame whose appearance matched `appearance`
  int64_t verified_ns = 0;            // timestamp of the last verified detection (or teach)
  int frames_since_verified = 0;
  double verified_confidence = 1.0;
  TrackIdentity identity;
  bool trackable_only = false;        // no model to verify with
  ImageMotion motion;                 // the constant-velocity prior (set by the track manager)
  // The backend this track follows its region with, when the method chooses per track
  // (track_method auto, chosen at each seed); null: TrackOptions::method's.
  const class TrackBackend* backend = nullptr;
};

// The failure test's checks, in the order PredictTrack runs them: a track whose prediction fails
// one ends, and says which (TrackPrediction::check).
inline constexpr const char* kTrackChecks[] = {
    "previous_frame",  // the track has a previous frame of this frame's size
    "motion",          // the backend followed the region (points, forward-backward, fit; CSRT)
    "step_scale",      // the region's scale changed at most track_max_step_scale in one step
    "shape",           // the tracked region passes the shape checks (HomographyDegeneracy)
    "appearance",      // it still looks like the verified detection (or the bridge carries it)
                       // and like itself on the track's previous frame
    "unverified",      // at most track_max_frames frames and track_max_gap_s since a verification
};

struct TrackPrediction {
  bool ok = false;           // every test passed: may be reported as TRACKED
  bool geometry_ok = false;  // motion and shape passed (appearance may not): may guide matching
  std::string reason;        // why not, for logs
  // The failure test's check that refused it, one of kTrackChecks ("" when ok).
  std::string check;
  Homography frame_from_teach = Homography::eye();
  Polygon polygon;  // observed px
  std::vector<cv::Point2f> points;
  double ncc = 0.0;
  AppearancePatch appearance;  // the predicted region's, on the current frame
  bool normalised = false;     // Lucas-Kanade fell back to the normalised frames
  bool bridged = false;        // reported by the appearance bridge
  double ncc_previous = 0.0;   // against the track's previous frame (the continuity test, or the bridge)
  double ncc_normalised = 0.0;  // of the contrast-normalised patches (when the bridge needed it)
  std::vector<RingPoint> ring;  // the ring, moved to the current frame
  int ring_aged = 0;            // ring corners tracked for bridge_motion_frames or more
  int ring_moving_with = 0;     // ... of them, those that moved with the region
  double ring_explained = 1.0;  // ... their share
  std::string photometric;      // the evidence of a photometric change (when the bridge was tried)
  int num_points = 0;
  double confidence = 0.0;
  double step_s = 0.0;  // from the track's last frame to this one
};

// Seeds `track` on `frame` from a verified region: corners inside the polygon, the appearance;
// the ring the caller left in `track` (its corners on this frame) is kept and topped up.
void SeedTrack(Track* track, const TrackFrame& frame, const CameraCalibration& camera,
               const Homography& frame_from_teach, const TrackOptions& options);

// The confidence `track` reports at `now_ns`: its last verification's, halved every
// confidence_half_life_s since.
double DecayedConfidence(const Track& track, int64_t now_ns, const TrackOptions& options);

// The contrast-normalised pyramids (TrackOptions::normalise_window_px) of the frames the tracks
// of one camera use on one frame: each is built once however many tracks fall back to it (a
// change of light makes every track of the camera fall back on the same frame pair). It holds
// the frames' pixels by reference: keep it no longer than the frames, one Detect call.
class NormalisedFrames {
 public:
  // The pyramid of `grey` (built on first use; frames are told apart by their pixel buffer).
  const std::vector<cv::Mat>& For(const cv::Mat& grey, const TrackOptions& options);
  int built() const { return built_; }  // pyramids built so far

 private:
  struct Entry {
    cv::Mat grey;  // keeps the buffer (and so the key) alive
    std::vector<cv::Mat> pyramid;
  };
  std::deque<Entry> entries_;  // a deque: references handed out stay valid as it grows
  int built_ = 0;
};

// Predicts `track` from its last frame to `current` and applies the failure test. The csrt
// backend's tracker state moves to `current` (a track whose prediction is not taken is ended or
// re-seeded by the caller). `normalised`, when given, supplies (and keeps) the normalised
// pyramids of the Lucas-Kanade fallback; without it they are built for this call alone.
TrackPrediction PredictTrack(Track& track, const TrackFrame& current, const CameraCalibration& camera,
                             int frame_width, int frame_height, const TrackOptions& options,
                             NormalisedFrames* normalised = nullptr);

// Moves `track` to the accepted (geometry_ok) prediction on `current`: its points are the motion's
// inliers, topped up with new corners inside the region when fewer than half are left.
void AdvanceTrack(Track* track, const TrackPrediction& prediction, const TrackFrame& current,
                  const TrackOptions& options);

// The gesture polygon's appearance in `grey` under `frame_from_teach`.
AppearancePatch WarpAppearance(const cv::Mat& grey, const Homography& frame_from_teach,
                               const Polygon& teach_gesture_undistorted);
// Normalised cross-correlation of two patches over their common mask, in [-1, 1].
double PatchNcc(const AppearancePatch& a, const AppearancePatch& b);

}  // namespace reacq
