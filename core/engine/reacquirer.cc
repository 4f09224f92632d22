#include "core/engine/reacquirer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <sstream>

#include <opencv2/core/utility.hpp>
#include <spdlog/spdlog.h>

#include "core/augmentation/augmentation.h"
#include "core/features/features.h"
#include "core/geometry/homography.h"
#include "core/matching/guided.h"
#include "core/matching/matcher.h"
#include "core/tracking/track.h"

namespace reacq {

// One object in memory, with what matching needs precomputed.
struct Reacquirer::Entry {
  Object object;
  int64_t last_view_counter = 0;    // detect_counter_ when a view was last added
  // The camera whose frame gave the last view, and its frame count then: when that camera sees
  // the object again, the frame gap counts its frames only (other cameras' traffic is no sign
  // that this one moved); seen by another camera, or after a view from another server (none),
  // every frame counts.
  std::optional<std::string> last_view_camera;
  int64_t last_view_camera_frames = 0;
};

// The short-term tracks of one camera's objects.
struct Reacquirer::CameraTracks {
  std::mutex mutex;  // held for a whole Detect of this camera's frame
  int64_t last_use = 0;  // Reacquirer::tracks_uses_ at the camera's last TracksFor (tracks_mutex_)
  std::map<int64_t, Track> tracks;  // by object id
  int64_t frames = 0;
  // The verified detections of this camera's last frame, whose tracks are seeded only when the
  // camera's next frame follows within track_max_step_s: on a 2 Hz stream no track is ever used,
  // and seeding one per detected object (corners, appearance, the frame's pyramid) cost as much
  // as the reacquisition on a frame showing dozens of known objects.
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
  };
  std::map<int64_t, Followed> followed;  // by object id
  TrackFrame pending_frame;                // built when the frame had tracks, else empty
  cv::Mat pending_image;                   // a copy of the frame, when pending_frame is empty
  int64_t pending_ns = 0;
  CameraCalibration pending_camera;
  // Earlier frames' keypoints, with where each object was verified in them, for the static-scene
  // drift guard (AugmentationOptions::new_view_static_keyframes): oldest first, one frame every
  // new_view_static_spacing_s that had a verified detection, at most new_view_static_keyframes.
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
  void ClearPending() {
    pending.clear();
    pending_frame = TrackFrame();
    pending_image.release();
  }
};

namespace {

// Two keypoints this close (px) are one location for min_distinct_inliers: SIFT repeats a
// keypoint at the same sub-pixel position for each dominant orientation.
constexpr double kSameLocationPx = 1.0;

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string Trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

int EditDistance(const std::string& a, const std::string& b) {
  std::vector<int> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = static_cast<int>(j);
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = static_cast<int>(i);
    for (size_t j = 1; j <= b.size(); ++j) {
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] != b[j - 1])});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

Status CheckFrame(const Frame& frame) {
  if (frame.image.empty()) return InvalidArgument("frame image is empty");
  if (frame.image.depth() != CV_8U && frame.image.depth() != CV_16U) {
    return InvalidArgument("frame image must be 8- or 16-bit");
  }
  if (frame.robot_pose) {
    Status s = frame.robot_pose->Check();
    if (!s.ok()) return InvalidArgument("robot pose: " + s.message());
  }
  if (frame.calibration) REACQ_RETURN_IF_ERROR(frame.calibration->Check());
  return Status::Ok();
}

// Tracks keep a grey copy and a pyramid of their last frame: only frames within the engine's
// working size are tracked, so that this memory stays bounded (docs/MEMORY.md).
bool Trackable(const cv::Mat& image, const EngineOptions& options) {
  const int limit = options.features.max_working_side_px;
  return limit <= 0 || std::max(image.cols, image.rows) <= limit;
}

ObjectSummary Summarise(const Object& o, int min_model_keypoints) {
  ObjectSummary s;
  s.trackable_only = std::none_of(o.views.begin(), o.views.end(), [&](const View& v) {
    return v.num_keypoints() >= min_model_keypoints;
  });
  s.id = o.id;
  s.name = o.name;
  s.num_views = static_cast<int>(o.views.size());
  s.num_keypoints = o.views.empty() ? 0 : o.views[0].num_keypoints();
  s.created_ns = o.created_ns;
  s.last_seen = o.last_seen;
  s.world = o.world;
  return s;
}

Homography Inverse(const Homography& h) { return h.inv(); }

// Whether a verification carries the evidence the global drift guards ask of a new view.
bool PassesDriftGuards(double confidence, int inliers, const AugmentationOptions& guards) {
  return confidence >= guards.t_c_augment && inliers >= guards.min_inliers_for_new_view;
}

}  // namespace

namespace {

IndexOptions IndexOptionsFor(const EngineOptions& options) {
  IndexOptions o = options.index;
  o.exhaustive = options.matcher == "exhaustive";
  o.seed = options.ransac.seed;
  return o;
}

}  // namespace

Reacquirer::Reacquirer(const EngineOptions& options, ObjectStore* store)
    : options_(options),
      store_(store),
      index_(std::make_unique<DescriptorIndex>(IndexOptionsFor(options))) {}

Reacquirer::~Reacquirer() = default;

StatusOr<std::unique_ptr<Reacquirer>> Reacquirer::Create(const EngineOptions& options,
                                                         ObjectStore* store) {
  REACQ_RETURN_IF_ERROR(options.Check());
  std::unique_ptr<Reacquirer> engine(new Reacquirer(options, store));
  REACQ_RETURN_IF_ERROR(engine->Load());
  return engine;
}

Status Reacquirer::Load() {
  if (store_ == nullptr) return Status::Ok();
  StatusOr<std::vector<Object>> objects = store_->LoadAll();
  if (!objects.ok()) return objects.status();
  StatusOr<int64_t> next_id = store_->NextObjectId();  // ids of deleted objects stay used
  if (!next_id.ok()) return next_id.status();
  std::unique_lock lock(mutex_);
  next_object_id_ = std::max(next_object_id_, *next_id);
  index_->BeginBulkLoad();  // the tree is trained once, for the whole database
  for (Object& o : *objects) {
    auto entry = std::make_unique<Entry>();
    for (const View& v : o.views) index_->AddView(o.id, v.id, v.descriptors);
    next_object_id_ = std::max(next_object_id_, o.id + 1);
    const int64_t id = o.id;
    entry->object = std::move(o);
    objects_[id] = std::move(entry);
  }
  index_->EndBulkLoad();
  return Status::Ok();
}

Status Reacquirer::RegisterCamera(const std::string& camera_id,
                                  const CameraCalibration& calibration) {
  REACQ_RETURN_IF_ERROR(calibration.Check());
  std::unique_lock lock(mutex_);
  cameras_[camera_id] = calibration;
  return Status::Ok();
}

StatusOr<TeachResult> Reacquirer::Teach(const Frame& frame, const Polygon& gesture,
                                        const std::string& raw_name,
                                        const TeachOptions& teach_options) {
  REACQ_RETURN_IF_ERROR(CheckFrame(frame));
  const std::string name = Trim(raw_name);
  if (name.empty()) return InvalidArgument("object name is empty");
  REACQ_RETURN_IF_ERROR(ValidateGesture(gesture, frame.image.cols, frame.image.rows));
  if (frame.calibration) REACQ_RETURN_IF_ERROR(RegisterCamera(frame.camera_id, *frame.calibration));

  StatusOr<FeatureSet> features = ExtractFeatures(frame.image, options_.features);
  if (!features.ok()) return features.status();
  const std::vector<int> inside = KeypointsInPolygon(*features, gesture);
  bool trackable_only = false;
  if (static_cast<int>(inside.size()) < options_.min_model_keypoints) {
    std::string msg = "the gesture holds " + std::to_string(inside.size()) +
                      " keypoint(s); a model needs at least " +
                      std::to_string(options_.min_model_keypoints);
    if (!options_.track.enabled || !options_.track.allow_trackable_only ||
        teach_options.add_view_to_existing) {
      return FailedPrecondition(msg + " (circle a larger or more textured region)");
    }
    // Too few for a model: it may still be tracked while it stays in view.
    Track probe;
    probe.teach_gesture_undistorted = gesture;
    SeedTrack(&probe, MakeTrackFrame(frame.image, frame.timestamp_ns, options_.track),
              CameraCalibration{}, Homography::eye(), options_.track);
    if (static_cast<int>(probe.points.size()) < options_.track.min_points) {
      return FailedPrecondition(msg + ", and " + std::to_string(probe.points.size()) +
                                " corner(s) to track (tracking needs " +
                                std::to_string(options_.track.min_points) +
                                "): circle a larger or more textured region");
    }
    trackable_only = true;
  }
  const FeatureSet selected = SelectFeatures(*features, inside);

  std::unique_lock lock(mutex_);
  CameraCalibration camera;
  if (auto it = cameras_.find(frame.camera_id); it != cameras_.end()) camera = it->second;

  View view;
  view.timestamp_ns = frame.timestamp_ns;
  view.camera_id = frame.camera_id;
  view.from_user = true;
  view.gesture = gesture;
  view.teach_gesture_undistorted = UndistortPoints(camera, gesture);
  view.robot_pose = frame.robot_pose;
  view.image_width = frame.image.cols;
  view.image_height = frame.image.rows;
  view.points = selected.points;
  view.points_undistorted = UndistortPoints(camera, selected.points);
  view.descriptors = selected.descriptors;

  const std::string lower = Lower(name);
  Entry* existing = nullptr;
  for (auto& [id, e] : objects_) {
    if (Lower(e->object.name) == lower) existing = e.get();
  }

  TeachResult result;
  result.name = name;
  result.num_keypoints = view.num_keypoints();
  if (teach_options.add_view_to_existing) {
    if (existing == nullptr) {
      return NotFound("no object named '" + name + "' to add a view to");
    }
    Object& o = existing->object;
    view.id = o.next_view_id;
    // A user gesture on an existing object is its own reference: it is what the user circled.
    view.scale_to_teach = std::sqrt(Area(gesture) / std::max(1.0, Area(o.views[0].gesture)));
    if (store_) REACQ_RETURN_IF_ERROR(store_->InsertView(o.id, view));
    o.next_view_id = view.id + 1;
    index_->AddView(o.id, view.id, view.descriptors);
    o.views.push_back(std::move(view));
    MarkViewAdded(existing, frame.camera_id);
    result.object_id = o.id;
    result.view_id = o.views.back().id;
    result.num_views = static_cast<int>(o.views.size());
    result.name = o.name;
    spdlog::info("teach: added user view {} to object {} '{}' ({} keypoints)", result.view_id,
                 o.id, o.name, result.num_keypoints);
    return result;
  }
  if (existing != nullptr) {
    return AlreadyExists("an object named '" + existing->object.name + "' already exists (id " +
                         std::to_string(existing->object.id) + ")");
  }
  int64_t new_id = next_object_id_;
  if (store_) {
    StatusOr<int64_t> id = store_->NewObjectId(next_object_id_);
    if (!id.ok()) return id.status();
    if (objects_.count(*id) != 0) {
      return Internal("the store handed out object id " + std::to_string(*id) + ", already in use");
    }
    new_id = *id;
  }
  auto entry = std::make_unique<Entry>();
  Object& o = entry->object;
  o.id = new_id;
  o.name = name;
  o.created_ns = frame.timestamp_ns;
  view.id = 1;
  o.next_view_id = 2;
  o.views.push_back(std::move(view));
  if (frame.robot_pose) {
    o.world = WorldEstimate{frame.robot_pose->x_m, frame.robot_pose->y_m, frame.robot_pose->z_m,
                            frame.robot_pose->yaw_rad};
  }
  if (store_) REACQ_RETURN_IF_ERROR(store_->InsertObject(o));
  next_object_id_ = std::max(next_object_id_, o.id + 1);
  index_->AddView(o.id, o.views[0].id, o.views[0].descriptors);
  MarkViewAdded(entry.get(), frame.camera_id);
  result.object_id = o.id;
  result.view_id = o.views[0].id;
  result.num_views = 1;
  spdlog::info("teach: object {} '{}' from camera '{}' ({} keypoints)", o.id, o.name,
               o.views[0].camera_id, result.num_keypoints);
  result.trackable_only = trackable_only;
  if (trackable_only) {
    spdlog::info("teach: object {} '{}' is trackable only ({} keypoint(s) < {})", o.id, o.name,
                 result.num_keypoints, options_.min_model_keypoints);
  }
  const Polygon teach_gesture = o.views[0].teach_gesture_undistorted;
  objects_[o.id] = std::move(entry);
  lock.unlock();
  SeedTeachTrack(frame, camera, result.object_id, teach_gesture, trackable_only);
  return result;
}

void Reacquirer::MarkViewAdded(Entry* entry, const std::string& camera_id) {
  entry->last_view_counter = detect_counter_;
  entry->last_view_camera = camera_id;
  const auto it = camera_frames_.find(camera_id);
  entry->last_view_camera_frames = it == camera_frames_.end() ? 0 : it->second;
}

int64_t Reacquirer::FramesSinceLastView(const Entry& entry, const std::string& camera_id) const {
  if (entry.last_view_camera && camera_id == *entry.last_view_camera) {
    const auto it = camera_frames_.find(camera_id);
    return (it == camera_frames_.end() ? 0 : it->second) - entry.last_view_camera_frames;
  }
  return detect_counter_ - entry.last_view_counter;
}

std::shared_ptr<Reacquirer::CameraTracks> Reacquirer::TracksFor(const std::string& camera_id) {
  std::lock_guard<std::mutex> lock(tracks_mutex_);
  std::shared_ptr<CameraTracks>& slot = tracks_[camera_id];
  if (!slot) slot = std::make_shared<CameraTracks>();
  slot->last_use = ++tracks_uses_;
  std::shared_ptr<CameraTracks> mine = slot;
  const size_t cap = static_cast<size_t>(std::max(1, options_.track.max_cameras));
  while (tracks_.size() > cap) {
    auto oldest = tracks_.end();
    for (auto it = tracks_.begin(); it != tracks_.end(); ++it) {
      if (it->first != camera_id && (oldest == tracks_.end() ||
                                     it->second->last_use < oldest->second->last_use)) {
        oldest = it;
      }
    }
    if (oldest == tracks_.end()) break;
    spdlog::debug("track: camera '{}' dropped its tracks: more than {} cameras", oldest->first,
                  cap);
    tracks_.erase(oldest);
  }
  return mine;
}

namespace {

// TrackOptions::max_per_camera: true when a camera's `tracks` may hold one of `object_id` seeded
// at `confidence` at `now_ns`, after dropping the camera's least confident track if that one is
// less confident. A track's confidence is the one it would report now (DecayedConfidence).
bool RoomForTrack(std::map<int64_t, Track>* tracks, int64_t object_id, double confidence,
                  int64_t now_ns, const TrackOptions& options) {
  if (tracks->count(object_id) || static_cast<int>(tracks->size()) < options.max_per_camera) {
    return true;
  }
  const auto now = [&](const Track& t) { return DecayedConfidence(t, now_ns, options); };
  auto weakest = std::min_element(tracks->begin(), tracks->end(), [&](const auto& a, const auto& b) {
    return now(a.second) < now(b.second);
  });
  if (now(weakest->second) >= confidence) return false;
  spdlog::debug("track: object {} ends: its camera holds {} tracks (track_max_per_camera) and "
                "object {} is more confident",
                weakest->first, tracks->size(), object_id);
  tracks->erase(weakest);
  return true;
}

// The distinct frames (grey image and pyramid) a camera's tracks may hold between Detects: a track
// carried to a frame shares that frame with the camera's other tracks, but a Teach seeds its track
// on its own frame, and a track is left on its frame when an older one arrives. Past this, the
// tracks on the oldest frames end (they could be carried only from a frame that old), which
// bounds a camera's track memory whatever the order of its Teach and Detect calls
// (WorstCaseRssBytes, docs/MEMORY.md).
constexpr size_t kMaxTrackFramesPerCamera = 2;

void LimitTrackFrames(std::map<int64_t, Track>* tracks, const uchar* keep) {
  std::map<const uchar*, int64_t> frames;  // each distinct grey image, with its timestamp
  for (const auto& [id, t] : *tracks) frames.emplace(t.frame.grey.data, t.frame.timestamp_ns);
  while (frames.size() > kMaxTrackFramesPerCamera) {
    // The oldest frame other than `keep` (the frame just taught on, or the Detect's own).
    auto oldest = frames.end();
    for (auto it = frames.begin(); it != frames.end(); ++it) {
      if (it->first != keep && (oldest == frames.end() || it->second < oldest->second)) oldest = it;
    }
    if (oldest == frames.end()) break;
    for (auto it = tracks->begin(); it != tracks->end();) {
      if (it->second.frame.grey.data == oldest->first) {
        spdlog::debug("track: object {} ends: its camera's tracks hold more than {} frames",
                      it->first, kMaxTrackFramesPerCamera);
        it = tracks->erase(it);
      } else {
        ++it;
      }
    }
    frames.erase(oldest);
  }
}

}  // namespace

void Reacquirer::SeedTeachTrack(const Frame& frame, const CameraCalibration& camera,
                                int64_t object_id, const Polygon& teach_gesture_undistorted,
                                bool trackable_only) {
  if (!options_.track.enabled || !Trackable(frame.image, options_)) return;
  const std::shared_ptr<CameraTracks> ct = TracksFor(frame.camera_id);
  std::lock_guard<std::mutex> lock(ct->mutex);
  Track t;
  t.object_id = object_id;
  t.teach_gesture_undistorted = teach_gesture_undistorted;
  t.trackable_only = trackable_only;
  t.verified_confidence = 1.0;  // the user's own gesture
  t.identity = {1.0, std::numeric_limits<int>::max()};
  TrackFrame seed_frame = MakeTrackFrame(frame.image, frame.timestamp_ns, options_.track);
  // Teaches on one frame share its pyramid (LimitTrackFrames counts frames, not tracks); csrt
  // seeds from the image, which tracks do not keep.
  if (options_.track.method != "csrt") {
    for (const auto& [id, other] : ct->tracks) {
      if (other.frame.timestamp_ns == frame.timestamp_ns &&
          other.frame.grey.size() == seed_frame.grey.size() &&
          other.frame.grey.type() == seed_frame.grey.type() &&
          cv::norm(other.frame.grey, seed_frame.grey, cv::NORM_INF) == 0.0) {
        seed_frame = other.frame;
        break;
      }
    }
  }
  SeedTrack(&t, seed_frame, camera, Homography::eye(), options_.track);
  // The teach's chain is followed from now: its renewal window starts here, not when its track
  // is first carried to a frame.
  ct->followed[object_id] = {frame.timestamp_ns, t.identity};
  RoomForTrack(&ct->tracks, object_id, std::numeric_limits<double>::infinity(), frame.timestamp_ns,
               options_.track);
  const uchar* taught_on = t.frame.grey.data;
  ct->tracks[object_id] = std::move(t);
  LimitTrackFrames(&ct->tracks, taught_on);
}

StatusOr<DetectResult> Reacquirer::Detect(const Frame& frame) {
  REACQ_RETURN_IF_ERROR(CheckFrame(frame));
  if (frame.calibration) REACQ_RETURN_IF_ERROR(RegisterCamera(frame.camera_id, *frame.calibration));
  DetectResult result;
  const TrackOptions& topt = options_.track;

  // The camera's tracks are held for the whole frame: frames of one camera are taken in turn.
  const std::shared_ptr<CameraTracks> ct_ref = topt.enabled ? TracksFor(frame.camera_id) : nullptr;
  CameraTracks* ct = ct_ref.get();
  std::unique_lock<std::mutex> ct_lock;
  if (ct) ct_lock = std::unique_lock<std::mutex>(ct->mutex);
  if (ct && !Trackable(frame.image, options_)) {
    ct->tracks.clear();  // above the working size: no track memory (a cut for this camera)
    ct->ClearPending();
    ct = nullptr;
  }

  CameraCalibration camera;
  {
    std::shared_lock lock(mutex_);
    if (auto it = cameras_.find(frame.camera_id); it != cameras_.end()) camera = it->second;
  }

  // 1. Track predictions, from each track's last frame to this one.
  TrackFrame current;
  std::map<int64_t, TrackPrediction> predictions;
  if (ct) {
    const auto tt = std::chrono::steady_clock::now();
    // The last frame's detections become tracks now that a frame follows closely.
    if (!ct->pending.empty()) {
      const int64_t step_ns = frame.timestamp_ns - ct->pending_ns;
      if (step_ns > 0 && step_ns * 1e-9 <= topt.max_step_s) {
        const TrackFrame seed_frame =
            !ct->pending_frame.empty()
                ? ct->pending_frame
                : MakeTrackFrame(ct->pending_image, ct->pending_ns, topt);
        // The most confident first, for TrackOptions::max_per_camera.
        std::vector<std::pair<int64_t, const CameraTracks::PendingSeed*>> order;
        for (const auto& [id, p] : ct->pending) order.emplace_back(id, &p);
        std::stable_sort(order.begin(), order.end(), [](const auto& a, const auto& b) {
          return a.second->confidence > b.second->confidence;
        });
        for (const auto& [id, seed] : order) {
          const CameraTracks::PendingSeed& p = *seed;
          if (!RoomForTrack(&ct->tracks, id, p.confidence, ct->pending_ns, topt)) {
            spdlog::debug("track: object {} starts no track: camera '{}' holds {} tracks "
                          "(track_max_per_camera), none less confident",
                          id, frame.camera_id, ct->tracks.size());
            continue;
          }
          Track& t = ct->tracks[id];
          t = Track();
          t.object_id = id;
          t.teach_gesture_undistorted = p.teach_gesture_undistorted;
          t.trackable_only = false;
          t.verified_confidence = p.confidence;
          t.identity = p.identity;
          t.ring = p.ring;
          SeedTrack(&t, seed_frame, ct->pending_camera, p.frame_from_teach, topt);
        }
      }
      // An older frame seeds none of them; either way this frame's own verified detections
      // replace them below.
      if (step_ns > 0) ct->ClearPending();
    }
    // The Lucas-Kanade fallback's normalised pyramids, built once per frame for all the tracks
    // (at most the two frames the tracks sit on and this one; freed with this block).
    NormalisedFrames normalised;
    for (auto it = ct->tracks.begin(); it != ct->tracks.end();) {
      Track& t = it->second;
      const int64_t step_ns = frame.timestamp_ns - t.frame.timestamp_ns;
      if (step_ns <= 0 || step_ns * 1e-9 > topt.max_step_s) {
        if (step_ns > 0) {
          spdlog::debug("track: object {} ends: {:.3f} s since its last frame", t.object_id,
                        step_ns * 1e-9);
          it = ct->tracks.erase(it);
        } else {
          ++it;  // an older frame than the track's: left alone
        }
        continue;
      }
      if (current.empty()) current = MakeTrackFrame(frame.image, frame.timestamp_ns, topt);
      TrackPrediction& p = predictions[t.object_id];
      p = PredictTrack(t, current, camera, frame.image.cols, frame.image.rows, topt, &normalised);
      if (p.geometry_ok && topt.guided_augment_min_track_scale > 0.0) {
        // The motion from the track's last frame to this one, at the region's centre.
        const Homography motion = p.frame_from_teach * Inverse(t.frame_from_teach);
        const double step = LinearScale(
            motion, Centroid(Apply(t.frame_from_teach, t.teach_gesture_undistorted)));
        if (std::isfinite(step) && step > 0.0) {
          auto [m, inserted] = ct->motion_scale.try_emplace(t.object_id, 1.0);
          m->second *= step;
        }
      }
      ++it;
    }
    result.track_ms = MsSince(tt);
  }
  bool skip = false;
  if (ct) {
    ++ct->frames;
    if (topt.reacquire_every_n > 1 && !predictions.empty() &&
        ct->frames % topt.reacquire_every_n != 0) {
      // Not while a track is bridged: its appearance no longer matches the verified one.
      skip = std::all_of(predictions.begin(), predictions.end(),
                         [](const auto& p) { return p.second.ok && !p.second.bridged; });
    }
  }
  result.reacquisition_skipped = skip;

  const auto t0 = std::chrono::steady_clock::now();
  FeatureSet features;
  if (!skip) {
    StatusOr<FeatureSet> features_or = ExtractFeatures(frame.image, options_.features);
    if (!features_or.ok()) return features_or.status();
    features = std::move(features_or).value();
  } else {
    features.image_width = frame.image.cols;
    features.image_height = frame.image.rows;
  }
  result.num_frame_features = features.size();
  result.extract_ms = MsSince(t0);
  const auto t1 = std::chrono::steady_clock::now();

  std::vector<ViewHypothesis> hypotheses;
  std::vector<Detection> detections;
  // Per tracked object: the most guided correspondences of one of its views (where the track
  // puts it), when guided matching ran this frame.
  std::map<int64_t, int> guided_support;
  std::map<int64_t, Polygon> teach_gestures;  // of the objects whose tracks are (re)seeded
  if (!skip) {
    std::shared_lock lock(mutex_);
    const std::vector<cv::Point2d> frame_undistorted = UndistortPoints(camera, features.points);

    // Verification of one view's correspondences: RANSAC, confidence, sanity (Alg. 1).
    RansacOptions guided_ransac = options_.ransac;
    guided_ransac.simpler_model_fraction = topt.guided_simpler_model;
    auto verify = [&](const Object& o, int vi, const std::vector<Correspondence>& corr,
                      bool guided) -> std::optional<ViewHypothesis> {
      const View& view = o.views[vi];
      // A view too poor for a model (a trackable-only teach) is never verified from; and
      // inliers are a subset of the correspondences and the confidence grows with them, so a
      // view whose correspondences could not reach t_c even if all were inliers is skipped.
      if (view.num_keypoints() < options_.min_model_keypoints ||
          static_cast<int>(corr.size()) < options_.min_correspondences ||
          Confidence(static_cast<int>(corr.size()), view.num_keypoints(),
                     options_.confidence.alpha,
                     options_.confidence.max_view_size) < options_.confidence.t_c) {
        return std::nullopt;
      }
      std::vector<cv::Point2d> vp, fu, fd;
      for (const Correspondence& c : corr) {
        vp.push_back(view.points_undistorted[c.view_index]);
        fu.push_back(frame_undistorted[c.frame_index]);
        fd.push_back(features.points[c.frame_index]);
      }
      RansacReport rep =
          EstimateHomographyRansac(vp, fu, fd, camera, guided ? guided_ransac : options_.ransac);
      if (!rep.success || rep.num_inliers < options_.min_inliers) return std::nullopt;
      if (options_.min_distinct_inliers > 0) {
        const int bar = options_.min_distinct_inliers;
        const int in_frame = CountDistinctPoints(fd, rep.inlier_mask, kSameLocationPx, bar);
        const int in_view = in_frame < bar
                                ? in_frame
                                : CountDistinctPoints(vp, rep.inlier_mask, kSameLocationPx, bar);
        if (std::min(in_frame, in_view) < bar) {
          spdlog::debug(
              "detect: object {} view {} rejected{}: {} inliers at {} distinct {} ({} "
              "needed)",
              o.id, view.id, guided ? " (guided)" : "", rep.num_inliers,
              std::min(in_frame, in_view), in_frame < bar ? "frame locations" : "view locations",
              bar);
          return std::nullopt;
        }
      }
      const double c = Confidence(rep.num_inliers, view.num_keypoints(), options_.confidence.alpha,
                                  options_.confidence.max_view_size);
      if (c < options_.confidence.t_c) return std::nullopt;
      const std::string why =
          HomographyDegeneracy(rep.frame_from_view, view.teach_gesture_undistorted,
                               features.image_width, features.image_height,
                               options_.reasoning.sanity);
      if (!why.empty()) {
        spdlog::debug("detect: object {} view {} rejected{}: {}", o.id, view.id,
                      guided ? " (guided)" : "", why);
        return std::nullopt;
      }
      const Polygon gesture_hull = ConvexHull(view.teach_gesture_undistorted);
      const double anisotropy = Anisotropy(rep.frame_from_view, Centroid(gesture_hull));
      const std::string weak =
          WeakEvidenceFailure(c, rep.num_inliers, static_cast<int>(corr.size()), anisotropy,
                              options_.reasoning);
      if (!weak.empty()) {
        spdlog::debug("detect: object {} view {} rejected{}: {}", o.id, view.id,
                      guided ? " (guided)" : "", weak);
        return std::nullopt;
      }
      ViewHypothesis h;
      h.object_id = o.id;
      h.view_index = vi;
      h.view_id = view.id;
      h.frame_from_view = rep.frame_from_view;
      h.confidence = c;
      h.num_inliers = rep.num_inliers;
      h.num_matches = static_cast<int>(corr.size());
      h.polygon = DistortPoints(camera, Apply(rep.frame_from_view, view.teach_gesture_undistorted));
      h.guided = guided;
      h.anisotropy = anisotropy;
      for (size_t i = 0; i < fd.size(); ++i) {
        if (rep.inlier_mask[i]) h.inlier_points.push_back(fd[i]);
      }
      return h;
    };

    // 2a. Global matching: one pass over the shared index gives every view's correspondences;
    // RANSAC runs only on views with enough of them, in parallel, each with the same seed.
    // The objects followed on this camera have every view matched by the exact rule first
    // (IndexOptions::rematch_followed).
    std::vector<int64_t> followed_ids;
    if (ct) {
      for (const auto& [id, t] : ct->tracks) followed_ids.push_back(id);
      for (const auto& [id, f] : ct->followed) {
        const double age_s = (frame.timestamp_ns - f.ns) * 1e-9;
        if (age_s >= 0 && age_s <= topt.max_gap_s) followed_ids.push_back(id);
      }
    }
    std::vector<ViewMatches> candidates = index_->Match(
        features.descriptors, options_.matching, options_.min_correspondences, followed_ids);
    std::vector<std::optional<ViewHypothesis>> results(candidates.size());
    cv::parallel_for_(cv::Range(0, static_cast<int>(candidates.size())), [&](const cv::Range& r) {
      for (int ci = r.start; ci < r.end; ++ci) {
        const ViewMatches& vm = candidates[ci];
        auto it = objects_.find(vm.object_id);
        if (it == objects_.end()) continue;
        const Object& o = it->second->object;
        int vi = -1;
        for (size_t k = 0; k < o.views.size(); ++k) {
          if (o.views[k].id == vm.view_id) vi = static_cast<int>(k);
        }
        if (vi < 0) continue;
        results[ci] = verify(o, vi, vm.correspondences, false);
      }
    });

    // 2b. Guided matching: each view of a tracked object, near where the track puts it.
    std::vector<std::pair<int64_t, int>> guided_jobs;  // (object, view index)
    if (topt.guided) {
      for (const auto& [id, p] : predictions) {
        if (!p.geometry_ok) continue;
        auto it = objects_.find(id);
        if (it == objects_.end()) continue;
        const Object& o = it->second->object;
        for (int vi = 0; vi < static_cast<int>(o.views.size()); ++vi) {
          if (o.views[vi].num_keypoints() >= options_.min_correspondences) {
            guided_jobs.emplace_back(id, vi);
          }
        }
      }
    }
    std::vector<std::optional<ViewHypothesis>> guided_results(guided_jobs.size());
    std::vector<int> guided_counts(guided_jobs.size(), 0);
    if (!guided_jobs.empty()) {
      const FrameGrid grid(frame_undistorted, features.descriptors, topt.guided_radius_px);
      GuidedMatchOptions gopt;
      gopt.radius_px = topt.guided_radius_px;
      gopt.min_similarity = topt.guided_min_similarity;
      gopt.max_distance_ratio = topt.guided_max_distance_ratio;
      cv::parallel_for_(cv::Range(0, static_cast<int>(guided_jobs.size())),
                        [&](const cv::Range& r) {
                          for (int gi = r.start; gi < r.end; ++gi) {
                            const auto [id, vi] = guided_jobs[gi];
                            const Object& o = objects_.at(id)->object;
                            const View& view = o.views[vi];
                            const Homography frame_from_view =
                                predictions.at(id).frame_from_teach * view.teach_from_view;
                            const std::vector<cv::Point2d> predicted =
                                Apply(frame_from_view, view.points_undistorted);
                            const std::vector<Correspondence> near =
                                MatchGuided(view.descriptors, predicted, grid, gopt);
                            guided_counts[gi] = static_cast<int>(near.size());
                            std::optional<ViewHypothesis> h = verify(o, vi, near, true);
                            // A confirmation of the prediction, or nothing.
                            if (!h || HullIoU(h->polygon, predictions.at(id).polygon) <
                                          topt.guided_min_iou) {
                              continue;
                            }
                            if (topt.guided_refine_radius_px > 0) {
                              GuidedMatchOptions fine = gopt;
                              fine.radius_px = topt.guided_refine_radius_px;
                              fine.min_similarity = topt.guided_refine_similarity;
                              std::optional<ViewHypothesis> refined = verify(
                                  o, vi,
                                  MatchGuided(view.descriptors,
                                              Apply(h->frame_from_view, view.points_undistorted),
                                              grid, fine),
                                  true);
                              if (refined && refined->num_inliers > h->num_inliers &&
                                  HullIoU(refined->polygon, predictions.at(id).polygon) >=
                                      topt.guided_min_iou) {
                                h = std::move(refined);
                              }
                            }
                            if (h->num_inliers < topt.guided_min_inliers) continue;
                            guided_results[gi] = std::move(h);
                          }
                        });
    }
    for (size_t gi = 0; gi < guided_jobs.size(); ++gi) {
      int& best = guided_support[guided_jobs[gi].first];
      best = std::max(best, guided_counts[gi]);
    }
    // One hypothesis per view: the global one unless the guided one has more inliers.
    std::map<std::pair<int64_t, int64_t>, ViewHypothesis> per_view;
    auto keep = [&](std::optional<ViewHypothesis>& h) {
      if (!h) return;
      const auto key = std::make_pair(h->object_id, h->view_id);
      auto it = per_view.find(key);
      if (it == per_view.end() || h->num_inliers > it->second.num_inliers) {
        per_view[key] = std::move(*h);
      }
    };
    for (auto& h : results) keep(h);
    for (auto& h : guided_results) keep(h);
    for (auto& [key, h] : per_view) hypotheses.push_back(std::move(h));

    for (const ViewHypothesis& h : BestPerModel(hypotheses, options_.reasoning)) {
      const Object& o = objects_.at(h.object_id)->object;
      const View& view = o.views[h.view_index];
      Detection d;
      d.object_id = h.object_id;
      d.name = o.name;
      d.confidence = h.confidence;
      d.polygon = h.polygon;
      d.frame_from_view = h.frame_from_view;
      d.frame_from_teach = h.frame_from_view * Inverse(view.teach_from_view);
      d.view_id = h.view_id;
      d.view_index = h.view_index;
      d.num_inliers = h.num_inliers;
      d.num_matches = h.num_matches;
      d.guided = h.guided;
      d.anisotropy = h.anisotropy;
      detections.push_back(std::move(d));
    }
    if (ct) {
      for (const Detection& d : detections) {
        teach_gestures[d.object_id] = objects_.at(d.object_id)->object.views[0].teach_gesture_undistorted;
      }
    }
  }
  {
    const size_t before = detections.size();
    std::vector<ReportedRegion> incumbents;
    {
      std::lock_guard<std::mutex> reported_lock(reported_mutex_);
      if (auto it = last_reported_.find(frame.camera_id); it != last_reported_.end()) {
        incumbents = it->second;
      }
    }
    detections = ResolveOverlaps(std::move(detections), options_.reasoning, incumbents);
    result.overlaps_resolved = static_cast<int>(before - detections.size());
  }
  result.match_ms = MsSince(t1);

  // 3. Tracks: a verified detection re-seeds its object's track; an object not reacquired is
  // reported from its track while the failure test accepts it, unless the region is another
  // object's verified detection; every other track ends.
  if (ct) {
    std::vector<Detection> tracked;
    for (auto& [id, p] : predictions) {
      const bool reacquired =
          std::any_of(detections.begin(), detections.end(),
                      [id = id](const Detection& d) { return d.object_id == id; });
      if (reacquired) continue;
      auto it = ct->tracks.find(id);
      if (it == ct->tracks.end()) continue;
      bool ok = p.ok;
      if (ok && topt.min_guided_support > 0) {
        // What the track reports must still show some of the object's features where it says.
        auto support = guided_support.find(id);
        if (support != guided_support.end() && support->second < topt.min_guided_support) {
          ok = false;
          p.reason = std::to_string(support->second) +
                     " guided correspondence(s) where the track puts the object (< " +
                     std::to_string(topt.min_guided_support) + ")";
        }
      }
      if (ok) {
        for (const Detection& d : detections) {
          if (HullIoU(d.polygon, p.polygon) >= options_.reasoning.overlap_iou) {
            ok = false;
            p.reason = "the region is object " + std::to_string(d.object_id) + "'s detection";
          }
        }
      }
      if (!ok) {
        spdlog::debug("track: object {} lost: {}", id, p.reason);
        ct->tracks.erase(it);
        continue;
      }
      if (p.bridged) {
        spdlog::debug("track: object {} bridged on the frame at {} ns: appearance NCC {:.2f} ({}), "
                      "{:.2f} against the previous frame, {} of {} ring corners move with it{}",
                      id, frame.timestamp_ns, p.ncc, p.photometric, p.ncc_previous,
                      p.ring_moving_with, p.ring_aged,
                      p.normalised ? "; tracked on the contrast-normalised frames" : "");
      }
      AdvanceTrack(&it->second, p, current, topt);
      Detection d;
      d.object_id = id;
      d.source = DetectionSource::kTracked;
      d.bridged = p.bridged;
      d.confidence = p.confidence;
      d.polygon = p.polygon;
      d.frame_from_teach = p.frame_from_teach;
      d.frame_from_view = p.frame_from_teach;
      d.view_id = 0;
      d.view_index = -1;
      d.num_inliers = 0;
      d.num_matches = p.num_points;
      tracked.push_back(std::move(d));
    }
    // Verified detections (re)seed their tracks, deferred to the camera's next frame (see
    // CameraTracks::pending); until then the object has no track.
    ct->ClearPending();
    for (const Detection& d : detections) {  // all verified: tracked results come below
      // The chain's identity (TrackOptions::min_seed_confidence), from the object's track or a
      // chain followed within max_gap_s.
      TrackIdentity identity;
      bool continuing = false;
      if (auto prior = ct->tracks.find(d.object_id); prior != ct->tracks.end()) {
        continuing = true;
        identity = prior->second.identity;
        ct->tracks.erase(prior);
      } else if (auto f = ct->followed.find(d.object_id); f != ct->followed.end()) {
        const double age_s = (frame.timestamp_ns - f->second.ns) * 1e-9;
        if (age_s >= 0.0 && age_s <= topt.max_gap_s) {
          continuing = true;
          identity = f->second.identity;
        }
      }
      // The identity is the best verification that passes the drift guards, else the best one.
      if (!d.guided) {
        const AugmentationOptions& g = options_.augmentation;
        const bool passes = PassesDriftGuards(d.confidence, d.num_inliers, g);
        const bool held = PassesDriftGuards(identity.confidence, identity.inliers, g);
        if ((passes && !held) || (passes == held && d.confidence > identity.confidence)) {
          identity = {d.confidence, d.num_inliers};
        }
      }
      if (!continuing &&
          (d.confidence < topt.min_seed_confidence || d.num_inliers < topt.min_seed_inliers)) {
        spdlog::debug("track: object {} not tracked: a first sight of confidence {:.3f} with {} "
                      "inliers (a track starts at {} and {})",
                      d.object_id, d.confidence, d.num_inliers, topt.min_seed_confidence,
                      topt.min_seed_inliers);
        continue;
      }
      CameraTracks::PendingSeed& p = ct->pending[d.object_id];
      p.frame_from_teach = d.frame_from_teach;
      p.teach_gesture_undistorted = teach_gestures[d.object_id];
      p.confidence = d.confidence;
      p.identity = identity;
      p.ring.clear();
      if (auto pr = predictions.find(d.object_id); pr != predictions.end() && pr->second.geometry_ok) {
        // Each ring corner keeps its offset from where the predicted motion put it: the
        // verification's correction of the region is not motion of the ring.
        const Homography correction = Inverse(d.frame_from_teach) * pr->second.frame_from_teach;
        p.ring = pr->second.ring;
        for (RingPoint& r : p.ring) {
          for (cv::Point2d& anchor : r.teach) anchor = Apply(correction, anchor);
        }
      }
    }
    // Stamped with the last frame each was carried to (a track left alone on an older frame
    // keeps its own time), never moved back.
    auto stamp = [&](int64_t id, int64_t ns, const TrackIdentity& identity) {
      CameraTracks::Followed& f = ct->followed[id];
      if (ns >= f.ns) f = {ns, identity};
    };
    for (const auto& [id, t] : ct->tracks) stamp(id, t.frame.timestamp_ns, t.identity);
    for (const auto& [id, p] : ct->pending) stamp(id, frame.timestamp_ns, p.identity);
    // Pruned past the window, and when far in this frame's future (the camera's clock was reset).
    for (auto it = ct->followed.begin(); it != ct->followed.end();) {
      const double age_s = (frame.timestamp_ns - it->second.ns) * 1e-9;
      it = age_s > topt.max_gap_s || age_s < -topt.max_gap_s ? ct->followed.erase(it)
                                                              : std::next(it);
    }
    LimitTrackFrames(&ct->tracks, current.grey.data);
    if (!ct->pending.empty()) {
      ct->pending_ns = frame.timestamp_ns;
      ct->pending_camera = camera;
      if (!current.empty()) {
        ct->pending_frame = current;
        // Only the csrt backend seeds from the frame itself; else the request's image is freed.
        if (topt.method != "csrt") ct->pending_frame.image.release();
      } else {
        ct->pending_image = frame.image.clone();
      }
    }
    if (!tracked.empty()) {
      std::shared_lock lock(mutex_);
      for (Detection& d : tracked) {
        auto it = objects_.find(d.object_id);
        if (it == objects_.end()) {
          ct->tracks.erase(d.object_id);
          continue;
        }
        d.name = it->second->object.name;
        detections.push_back(std::move(d));
      }
    }
    std::stable_sort(detections.begin(), detections.end(),
                     [](const Detection& a, const Detection& b) { return a.confidence > b.confidence; });
  }

  // Bookkeeping and augmentation change the models: exclusive lock. Objects may have been removed
  // or changed since the shared section; everything is looked up again by id. Tracked results
  // are reported only: they neither update last-seen nor add views.
  std::unique_lock lock(mutex_);
  ++detect_counter_;
  ++camera_frames_[frame.camera_id];
  // The frame's last-seen records are written together (one commit) after the loop.
  std::vector<LastSeenUpdate> last_seen_updates;
  for (const Detection& d : detections) {
    if (d.source != DetectionSource::kReacquired) continue;
    auto it = objects_.find(d.object_id);
    if (it == objects_.end()) continue;
    Entry& entry = *it->second;
    Object& o = entry.object;
    if (d.view_index < 0 || d.view_index >= static_cast<int>(o.views.size()) ||
        o.views[d.view_index].id != d.view_id) {
      continue;  // the model changed under us; skip this frame's bookkeeping for it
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
    if (store_) last_seen_updates.push_back({o.id, seen, world});
    o.last_seen = seen;
    if (world) o.world = world;

    std::vector<ViewHypothesis> matching;
    const ViewHypothesis* best = nullptr;
    for (const ViewHypothesis& h : hypotheses) {
      if (h.object_id == o.id) matching.push_back(h);
    }
    for (const ViewHypothesis& h : matching) {
      if (h.view_id == d.view_id) best = &h;
    }
    if (best == nullptr) continue;
    AugmentationOptions guards = options_.augmentation;
    if (best->guided) {
      auto pred = predictions.find(o.id);
      const double agree =
          pred == predictions.end() ? 0.0 : HullIoU(d.polygon, pred->second.polygon);
      if (agree < topt.guided_augment_min_iou) {
        spdlog::debug("augment: object {} not augmented: guided region overlaps the track's by {}",
                      o.id, agree);
        continue;
      }
      if (topt.guided_augment_max_anisotropy > 0.0 &&
          !(best->anisotropy <= topt.guided_augment_max_anisotropy)) {
        spdlog::debug("augment: object {} not augmented: guided, anisotropy {:.3f} above {}", o.id,
                      best->anisotropy, topt.guided_augment_max_anisotropy);
        continue;
      }
      if (topt.guided_augment_min_track_scale > 0.0) {
        double moved = 1.0;
        if (ct) {
          if (auto m = ct->motion_scale.find(o.id); m != ct->motion_scale.end()) moved = m->second;
        }
        const double change = std::max(moved, 1.0 / moved);
        if (!(change >= topt.guided_augment_min_track_scale)) {
          spdlog::debug(
              "augment: object {} not augmented: guided, and its track's own scale changed by "
              "{:.3f} since its last view (< {})",
              o.id, change, topt.guided_augment_min_track_scale);
          continue;
        }
      }
      if (topt.guided_augment_needs_identity) {
        const CameraTracks::PendingSeed* seed = nullptr;
        if (ct) {
          if (auto s = ct->pending.find(o.id); s != ct->pending.end()) seed = &s->second;
        }
        if (seed == nullptr || !PassesDriftGuards(seed->identity.confidence,
                                                  seed->identity.inliers, options_.augmentation)) {
          spdlog::debug(
              "augment: object {} not augmented: guided, and its track was never verified "
              "globally at the drift guards (best {:.3f}, {} inliers)",
              o.id, seed ? seed->identity.confidence : 0.0, seed ? seed->identity.inliers : 0);
          continue;
        }
      }
      guards.h_min = topt.guided_h_min;
      guards.min_frame_gap = std::max(guards.min_frame_gap, topt.guided_min_frame_gap);
      guards.min_inliers_for_new_view = topt.guided_min_inliers_for_new_view;
      guards.t_c_augment = topt.guided_t_c_augment;
    }
    const AugmentationDecision decision =
        DecideAugmentation(o, matching, *best, frame.robot_pose,
                           FramesSinceLastView(entry, frame.camera_id), guards);
    if (!decision.add) {
      spdlog::debug("augment: object {} not augmented: {}", o.id, decision.reason);
      continue;
    }
    // The virtual gesture is the reconstituted polygon; its keypoints are this frame's features
    // inside it, and, with new_view_inlier_hull_scale, inside the part the inliers verified.
    std::vector<int> inside = KeypointsInPolygon(features, d.polygon);
    if (const double hull_scale = options_.augmentation.new_view_inlier_hull_scale;
        hull_scale > 0.0) {
      const Polygon support = ScaledAboutCentroid(ConvexHull(best->inlier_points), hull_scale);
      const size_t before = inside.size();
      inside.erase(std::remove_if(inside.begin(), inside.end(),
                                  [&](int i) {
                                    return support.size() < 3 ||
                                           !PointInPolygon(support, features.points[i]);
                                  }),
                   inside.end());
      spdlog::debug("augment: object {}: {} of the region's {} keypoints inside the inliers' hull",
                    o.id, inside.size(), before);
    }
    if (ct && options_.augmentation.new_view_static_keyframes > 0 && !inside.empty()) {
      // The static-scene guard: the region's keypoints an earlier frame showed at the same
      // place while the object was verified elsewhere are the scene's.
      const cv::Rect2d box = BoundingBox(d.polygon);
      std::vector<bool> scene(inside.size(), false);
      int frames_used = 0;
      for (const CameraTracks::Keyframe& k : ct->keyframes) {
        if (k.features.image_width != features.image_width ||
            k.features.image_height != features.image_height || k.ns >= frame.timestamp_ns) {
          continue;
        }
        auto there = k.verified.find(o.id);
        if (there == k.verified.end() || (BoundingBox(there->second) & box).area() > 0.0) {
          continue;
        }
        ++frames_used;
        const std::vector<bool> there_then = SeenAtTheSamePlace(
            features, inside, k.features, options_.augmentation.new_view_static_radius_px);
        for (size_t i = 0; i < scene.size(); ++i) scene[i] = scene[i] || there_then[i];
      }
      std::vector<int> kept;
      for (size_t i = 0; i < inside.size(); ++i) {
        if (!scene[i]) kept.push_back(inside[i]);
      }
      spdlog::debug(
          "augment: object {}: {} of the region's {} keypoints were the scene's in {} earlier "
          "frame(s) with the object elsewhere",
          o.id, inside.size() - kept.size(), inside.size(), frames_used);
      inside = std::move(kept);
    }
    if (static_cast<int>(inside.size()) < options_.min_model_keypoints) {
      spdlog::debug("augment: object {} not augmented: {} keypoints left in the region (< {})",
                    o.id, inside.size(), options_.min_model_keypoints);
      continue;
    }
    const FeatureSet selected = SelectFeatures(features, inside);
    const View& source = o.views[d.view_index];
    View view;
    view.id = o.next_view_id;
    view.timestamp_ns = frame.timestamp_ns;
    view.camera_id = frame.camera_id;
    view.from_user = false;
    view.gesture = d.polygon;
    view.teach_gesture_undistorted = Apply(d.frame_from_view, source.teach_gesture_undistorted);
    view.teach_from_view = source.teach_from_view * Inverse(d.frame_from_view);
    view.robot_pose = frame.robot_pose;
    view.image_width = features.image_width;
    view.image_height = features.image_height;
    view.points = selected.points;
    view.points_undistorted = UndistortPoints(camera, selected.points);
    view.descriptors = selected.descriptors;
    const Homography view_from_teach = Inverse(view.teach_from_view);
    view.scale_to_teach =
        LinearScale(view_from_teach, Centroid(o.views[0].teach_gesture_undistorted));
    if (!std::isfinite(view.scale_to_teach) || view.scale_to_teach <= 0) continue;

    const bool replacing = decision.replace_view_index >= 1;
    const int64_t replaced = replacing ? o.views[decision.replace_view_index].id : 0;
    if (store_) {
      // One transaction for a replacement: memory changes only after the store said OK.
      Status s =
          replacing ? store_->ReplaceView(o.id, view, replaced) : store_->InsertView(o.id, view);
      if (!s.ok()) {
        spdlog::warn("store: new view of object {} not saved, not added: {}", o.id, s.ToString());
        continue;
      }
    }
    if (decision.replace_view_index >= 1) {
      index_->RemoveView(o.id, replaced);
      o.views.erase(o.views.begin() + decision.replace_view_index);
    }
    o.next_view_id = view.id + 1;
    index_->AddView(o.id, view.id, view.descriptors);
    ViewAdded added{o.id,  view.id, replaced, view.scale_to_teach, decision.reason,
                    d.guided, d.polygon};
    spdlog::info("augment: object {} '{}' +view {} ({} keypoints, scale {:.2f} to teach; {})", o.id,
                 o.name, view.id, view.num_keypoints(), view.scale_to_teach, decision.reason);
    o.views.push_back(std::move(view));
    MarkViewAdded(&entry, frame.camera_id);
    if (ct) ct->motion_scale[o.id] = 1.0;
    result.views_added.push_back(added);
  }
  if (store_ && !last_seen_updates.empty()) {
    Status s = store_->UpdateLastSeenBatch(last_seen_updates);
    if (!s.ok()) {
      spdlog::warn("store: last-seen of {} object(s) not saved: {}", last_seen_updates.size(),
                   s.ToString());
    }
  }
  if (const int keep = options_.augmentation.new_view_static_keyframes;
      ct && keep > 0 && !skip) {
    // This frame becomes an earlier frame of the static-scene guard when it verified an object
    // and the last one is new_view_static_spacing_s old (a clock that went back starts afresh).
    std::map<int64_t, Polygon> verified;
    for (const Detection& d : detections) {
      if (d.source == DetectionSource::kReacquired) verified[d.object_id] = d.polygon;
    }
    // In double: a client's timestamps are not bounded, and their difference could overflow.
    const double since_ns =
        ct->keyframes.empty() ? std::numeric_limits<double>::infinity()
                              : static_cast<double>(frame.timestamp_ns) -
                                    static_cast<double>(ct->keyframes.back().ns);
    if (since_ns < -topt.max_gap_s * 1e9) {
      ct->keyframes.clear();  // the camera's clock went back: its earlier frames are not earlier
    }
    const double spacing_ns = options_.augmentation.new_view_static_spacing_s * 1e9;
    if (!verified.empty() && (ct->keyframes.empty() || since_ns >= spacing_ns)) {
      ct->keyframes.push_back({frame.timestamp_ns, std::move(features), std::move(verified)});
      while (static_cast<int>(ct->keyframes.size()) > keep) ct->keyframes.pop_front();
    }
  }
  {
    std::vector<ReportedRegion> reported;
    for (const Detection& d : detections) reported.push_back({d.object_id, d.polygon});
    std::lock_guard<std::mutex> reported_lock(reported_mutex_);
    last_reported_[frame.camera_id] = std::move(reported);
  }
  result.detections = detections;
  return result;
}

std::vector<ObjectSummary> Reacquirer::ListObjects() const {
  std::shared_lock lock(mutex_);
  std::vector<ObjectSummary> out;
  for (const auto& [id, e] : objects_) out.push_back(Summarise(e->object, options_.min_model_keypoints));
  return out;
}

StatusOr<Object> Reacquirer::GetObject(int64_t id) const {
  std::shared_lock lock(mutex_);
  auto it = objects_.find(id);
  if (it == objects_.end()) return NotFound("no object with id " + std::to_string(id));
  return it->second->object;
}

StatusOr<ObjectSummary> Reacquirer::GetSummary(int64_t id) const {
  std::shared_lock lock(mutex_);
  auto it = objects_.find(id);
  if (it == objects_.end()) return NotFound("no object with id " + std::to_string(id));
  return Summarise(it->second->object, options_.min_model_keypoints);
}

StatusOr<ObjectSummary> Reacquirer::QueryByName(const std::string& raw_name) const {
  const std::string name = Trim(raw_name);
  if (name.empty()) return InvalidArgument("object name is empty");
  std::shared_lock lock(mutex_);
  for (const auto& [id, e] : objects_) {
    if (e->object.name == name) return Summarise(e->object, options_.min_model_keypoints);
  }
  const std::string lower = Lower(name);
  for (const auto& [id, e] : objects_) {
    if (Lower(e->object.name) == lower) return Summarise(e->object, options_.min_model_keypoints);
  }
  std::vector<std::pair<int, std::string>> scored;
  for (const auto& [id, e] : objects_) {
    scored.emplace_back(EditDistance(lower, Lower(e->object.name)), e->object.name);
  }
  std::sort(scored.begin(), scored.end());
  std::ostringstream m;
  m << "no object named '" << name << "'";
  if (scored.empty()) {
    m << " (no objects are known yet)";
  } else {
    m << "; closest: ";
    for (size_t i = 0; i < std::min<size_t>(3, scored.size()); ++i) {
      m << (i ? ", " : "") << "'" << scored[i].second << "'";
    }
  }
  return NotFound(m.str());
}

Status Reacquirer::RenameObject(int64_t id, const std::string& raw_name) {
  const std::string name = Trim(raw_name);
  if (name.empty()) return InvalidArgument("new name is empty");
  std::unique_lock lock(mutex_);
  auto it = objects_.find(id);
  if (it == objects_.end()) return NotFound("no object with id " + std::to_string(id));
  for (const auto& [other, e] : objects_) {
    if (other != id && Lower(e->object.name) == Lower(name)) {
      return AlreadyExists("an object named '" + e->object.name + "' already exists (id " +
                           std::to_string(other) + ")");
    }
  }
  if (store_) REACQ_RETURN_IF_ERROR(store_->RenameObject(id, name));
  spdlog::info("rename: object {} '{}' -> '{}'", id, it->second->object.name, name);
  it->second->object.name = name;
  return Status::Ok();
}

Status Reacquirer::RemoveObject(int64_t id) {
  std::unique_lock lock(mutex_);
  auto it = objects_.find(id);
  if (it == objects_.end()) return NotFound("no object with id " + std::to_string(id));
  if (store_) REACQ_RETURN_IF_ERROR(store_->DeleteObject(id));
  spdlog::info("delete: object {} '{}'", id, it->second->object.name);
  index_->RemoveObject(id);
  objects_.erase(it);
  return Status::Ok();
}

int Reacquirer::num_objects() const {
  std::shared_lock lock(mutex_);
  return static_cast<int>(objects_.size());
}

int Reacquirer::num_views() const {
  std::shared_lock lock(mutex_);
  int n = 0;
  for (const auto& [id, e] : objects_) n += static_cast<int>(e->object.views.size());
  return n;
}

// ---- Changes another server made to a shared store ------------------------------------------

void Reacquirer::ApplyExternalObject(Object object) {
  std::unique_lock lock(mutex_);
  const int64_t id = object.id;
  auto it = objects_.find(id);
  if (it != objects_.end()) {
    index_->RemoveObject(id);
    // What this server saw most recently stays (the store merges last-seen records by time).
    const Object& old = it->second->object;
    if (old.last_seen &&
        (!object.last_seen || object.last_seen->timestamp_ns < old.last_seen->timestamp_ns)) {
      object.last_seen = old.last_seen;
    }
  }
  auto entry = std::make_unique<Entry>();
  entry->last_view_counter = detect_counter_;  // no camera of this server gave it
  for (const View& v : object.views) index_->AddView(id, v.id, v.descriptors);
  for (const View& v : object.views) object.next_view_id = std::max(object.next_view_id, v.id + 1);
  next_object_id_ = std::max(next_object_id_, id + 1);
  spdlog::info("sync: object {} '{}' ({} views) from another server", id, object.name,
               object.views.size());
  entry->object = std::move(object);
  objects_[id] = std::move(entry);
}

Status Reacquirer::ApplyExternalView(int64_t object_id, View view, int64_t replaced_view_id) {
  std::unique_lock lock(mutex_);
  auto it = objects_.find(object_id);
  if (it == objects_.end()) return NotFound("no object with id " + std::to_string(object_id));
  Object& o = it->second->object;
  if (replaced_view_id > 0) {
    for (size_t k = 1; k < o.views.size(); ++k) {  // never the teach view
      if (o.views[k].id == replaced_view_id) {
        index_->RemoveView(object_id, replaced_view_id);
        o.views.erase(o.views.begin() + static_cast<long>(k));
        break;
      }
    }
  }
  o.next_view_id = std::max(o.next_view_id, view.id + 1);
  for (const View& v : o.views) {
    if (v.id == view.id) return Status::Ok();
  }
  spdlog::info("sync: object {} '{}' +view {}{} from another server", object_id, o.name, view.id,
               replaced_view_id > 0 ? " replacing " + std::to_string(replaced_view_id) : "");
  index_->AddView(object_id, view.id, view.descriptors);
  o.views.push_back(std::move(view));
  it->second->last_view_counter = detect_counter_;
  it->second->last_view_camera.reset();  // no camera of this server gave it
  return Status::Ok();
}

Status Reacquirer::ApplyExternalRemoveView(int64_t object_id, int64_t view_id) {
  std::unique_lock lock(mutex_);
  auto it = objects_.find(object_id);
  if (it == objects_.end()) return NotFound("no object with id " + std::to_string(object_id));
  Object& o = it->second->object;
  for (size_t k = 1; k < o.views.size(); ++k) {
    if (o.views[k].id == view_id) {
      index_->RemoveView(object_id, view_id);
      o.views.erase(o.views.begin() + static_cast<long>(k));
      break;
    }
  }
  return Status::Ok();
}

Status Reacquirer::ApplyExternalRename(int64_t object_id, const std::string& new_name) {
  std::unique_lock lock(mutex_);
  auto it = objects_.find(object_id);
  if (it == objects_.end()) return NotFound("no object with id " + std::to_string(object_id));
  if (it->second->object.name != new_name) {
    spdlog::info("sync: object {} '{}' renamed '{}' by another server", object_id,
                 it->second->object.name, new_name);
    it->second->object.name = new_name;
  }
  return Status::Ok();
}

void Reacquirer::ApplyExternalDelete(int64_t object_id) {
  std::unique_lock lock(mutex_);
  auto it = objects_.find(object_id);
  if (it == objects_.end()) return;
  spdlog::info("sync: object {} '{}' deleted by another server", object_id,
               it->second->object.name);
  index_->RemoveObject(object_id);
  objects_.erase(it);
}

int64_t Reacquirer::num_keypoints() const {
  std::shared_lock lock(mutex_);
  int64_t n = 0;
  for (const auto& [id, e] : objects_) {
    for (const View& v : e->object.views) n += v.num_keypoints();
  }
  return n;
}

}  // namespace reacq
