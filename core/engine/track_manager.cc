#include "core/engine/track_manager.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"
#include "core/tracking/backend.h"

namespace reacq {

bool Trackable(const cv::Mat& image, const EngineOptions& options) {
  const int limit = options.features.max_working_side_px;
  return limit <= 0 || std::max(image.cols, image.rows) <= limit;
}

bool PassesDriftGuards(double confidence, int inliers, const AugmentationOptions& guards) {
  return confidence >= guards.t_c_augment && inliers >= guards.min_inliers_for_new_view;
}

namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// TrackOptions::max_per_camera: true when a camera's `tracks` may hold one of `object_id` seeded
// at `confidence` at `now_ns`, after dropping the camera's least confident track if that one is
// less confident. A track's confidence is the one it would report now (DecayedConfidence).
bool RoomForTrack(std::map<int64_t, Track>* tracks, int64_t object_id, double confidence,
                  int64_t now_ns, const TrackOptions& options, std::vector<TrackEnd>* ended) {
  if (tracks->count(object_id) || static_cast<int>(tracks->size()) < options.max_per_camera) {
    return true;
  }
  const auto now = [&](const Track& t) { return DecayedConfidence(t, now_ns, options); };
  auto weakest =
      std::min_element(tracks->begin(), tracks->end(),
                       [&](const auto& a, const auto& b) { return now(a.second) < now(b.second); });
  if (now(weakest->second) >= confidence) return false;
  spdlog::debug(
      "track: object {} ends: its camera holds {} tracks (track_max_per_camera) and "
      "object {} is more confident",
      weakest->first, tracks->size(), object_id);
  ended->push_back({weakest->first, "max_per_camera",
                    "object " + std::to_string(object_id) + " is more confident"});
  tracks->erase(weakest);
  return true;
}

// The distinct frames (grey image and pyramid) a camera's tracks may hold between Detects: a track
// carried to a frame shares that frame with the camera's other tracks, but a Teach seeds its track
// on its own frame, and a track is left on its frame when an older one arrives. Past this, the
// tracks on the oldest frames end (they could be carried only from a frame that old), which
// bounds a camera's track memory whatever the order of its Teach and Detect calls
// (WorstCaseRssBytes, docs/MEMORY.md).
void LimitTrackFrames(std::map<int64_t, Track>* tracks, const uchar* keep,
                      std::vector<TrackEnd>* ended) {
  constexpr size_t kMax = TrackManager::kMaxTrackFramesPerCamera;
  std::map<const uchar*, int64_t> frames;  // each distinct grey image, with its timestamp
  for (const auto& [id, t] : *tracks) frames.emplace(t.frame.grey.data, t.frame.timestamp_ns);
  while (frames.size() > kMax) {
    // The oldest frame other than `keep` (the frame just taught on, or the Detect's own).
    auto oldest = frames.end();
    for (auto it = frames.begin(); it != frames.end(); ++it) {
      if (it->first != keep && (oldest == frames.end() || it->second < oldest->second)) oldest = it;
    }
    if (oldest == frames.end()) break;
    for (auto it = tracks->begin(); it != tracks->end();) {
      if (it->second.frame.grey.data == oldest->first) {
        spdlog::debug("track: object {} ends: its camera's tracks hold more than {} frames",
                      it->first, kMax);
        ended->push_back({it->first, "frame_limit", "its camera's tracks hold too many frames"});
        it = tracks->erase(it);
      } else {
        ++it;
      }
    }
    frames.erase(oldest);
  }
}

// The region's centroid and linear size (observed px), for the motion prior.
void ObserveRegion(ImageMotion* m, const Polygon& polygon, int64_t ns, const TrackOptions& options) {
  if (polygon.size() < 3) return;
  ObserveMotion(m, Centroid(polygon), std::sqrt(std::abs(Area(polygon))), ns, options);
}

}  // namespace

TrackManager::TrackManager(const EngineOptions& options) : options_(options) {}

const char* TrackStateName(TrackState state) {
  switch (state) {
    case TrackState::kConfirmed:
      return "confirmed";
    case TrackState::kCoasting:
      return "coasting";
    case TrackState::kLost:
      return "lost";
  }
  return "?";
}

std::map<int64_t, TrackState> TrackManager::States(const CameraTracks& ct, int64_t now_ns) {
  std::map<int64_t, TrackState> out;
  for (const TrackEnd& e : ct.ended) out[e.object_id] = TrackState::kLost;
  for (const auto& [id, t] : ct.tracks) {
    if (t.frame.timestamp_ns == now_ns) out[id] = TrackState::kCoasting;
  }
  if (ct.pending_ns == now_ns) {
    for (const auto& [id, p] : ct.pending) out[id] = TrackState::kConfirmed;
  }
  return out;
}

std::shared_ptr<CameraTracks> TrackManager::TracksFor(const std::string& camera_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::shared_ptr<CameraTracks>& slot = cameras_[camera_id];
  if (!slot) slot = std::make_shared<CameraTracks>();
  slot->last_use = ++uses_;
  std::shared_ptr<CameraTracks> mine = slot;
  const size_t cap = static_cast<size_t>(std::max(1, options_.track.max_cameras));
  while (cameras_.size() > cap) {
    auto oldest = cameras_.end();
    for (auto it = cameras_.begin(); it != cameras_.end(); ++it) {
      if (it->first != camera_id &&
          (oldest == cameras_.end() || it->second->last_use < oldest->second->last_use)) {
        oldest = it;
      }
    }
    if (oldest == cameras_.end()) break;
    spdlog::debug("track: camera '{}' dropped its tracks: more than {} cameras", oldest->first,
                  cap);
    cameras_.erase(oldest);
  }
  return mine;
}

TrackManager::Session TrackManager::Open(const std::string& camera_id, const cv::Mat& image) {
  Session s;
  if (!options_.track.enabled) return s;
  s.ref = TracksFor(camera_id);
  s.lock = std::unique_lock<std::mutex>(s.ref->mutex);
  s.state = s.ref.get();
  if (!Trackable(image, options_)) {
    s.state->tracks.clear();  // above the working size: no track memory (a cut for this camera)
    s.state->ClearPending();
    s.state = nullptr;
  }
  return s;
}

void TrackManager::SeedTeach(const Frame& frame, const CameraCalibration& camera, int64_t object_id,
                             const Polygon& teach_gesture_undistorted, bool trackable_only) {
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
  // Teaches on one frame share its pyramid (LimitTrackFrames counts frames, not tracks); a
  // backend that seeds from the image (csrt) needs the frame's own, which tracks do not keep.
  if (!BackendFor(options_.track.method).SeedsFromImage()) {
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
  CameraTracks::Followed& followed = ct->followed[object_id];
  followed.ns = frame.timestamp_ns;
  followed.identity = t.identity;
  followed.motion = ImageMotion();
  ObserveRegion(&followed.motion,
                DistortPoints(camera, teach_gesture_undistorted),
                frame.timestamp_ns, options_.track);
  t.motion = followed.motion;
  std::vector<TrackEnd> ended;  // a Teach reports no ends (CameraTracks::ended)
  RoomForTrack(&ct->tracks, object_id, std::numeric_limits<double>::infinity(), frame.timestamp_ns,
               options_.track, &ended);
  const uchar* taught_on = t.frame.grey.data;
  ct->tracks[object_id] = std::move(t);
  LimitTrackFrames(&ct->tracks, taught_on, &ended);
}

TrackPredictions TrackManager::Predict(CameraTracks& ct, const Frame& frame,
                                       const CameraCalibration& camera) const {
  const TrackOptions& topt = options_.track;
  TrackPredictions out;
  const auto tt = std::chrono::steady_clock::now();
  ct.ended.clear();
  // The last frame's detections become tracks now that a frame follows closely.
  if (!ct.pending.empty()) {
    const int64_t step_ns = frame.timestamp_ns - ct.pending_ns;
    if (step_ns > 0 && step_ns * 1e-9 <= topt.max_step_s) {
      const TrackFrame seed_frame = !ct.pending_frame.empty()
                                        ? ct.pending_frame
                                        : MakeTrackFrame(ct.pending_image, ct.pending_ns, topt);
      // The most confident first, for TrackOptions::max_per_camera.
      std::vector<std::pair<int64_t, const CameraTracks::PendingSeed*>> order;
      for (const auto& [id, p] : ct.pending) order.emplace_back(id, &p);
      std::stable_sort(order.begin(), order.end(), [](const auto& a, const auto& b) {
        return a.second->confidence > b.second->confidence;
      });
      for (const auto& [id, seed] : order) {
        const CameraTracks::PendingSeed& p = *seed;
        if (!RoomForTrack(&ct.tracks, id, p.confidence, ct.pending_ns, topt, &ct.ended)) {
          spdlog::debug(
              "track: object {} starts no track: camera '{}' holds {} tracks "
              "(track_max_per_camera), none less confident",
              id, frame.camera_id, ct.tracks.size());
          continue;
        }
        Track& t = ct.tracks[id];
        t = Track();
        t.object_id = id;
        t.teach_gesture_undistorted = p.teach_gesture_undistorted;
        t.trackable_only = false;
        t.verified_confidence = p.confidence;
        t.identity = p.identity;
        t.ring = p.ring;
        SeedTrack(&t, seed_frame, ct.pending_camera, p.frame_from_teach, topt);
      }
    }
    // An older frame seeds none of them; either way this frame's own verified detections
    // replace them in Update.
    if (step_ns > 0) ct.ClearPending();
  }
  // The Lucas-Kanade fallback's normalised pyramids, built once per frame for all the tracks
  // (at most the two frames the tracks sit on and this one; freed on return).
  NormalisedFrames normalised;
  for (auto it = ct.tracks.begin(); it != ct.tracks.end();) {
    Track& t = it->second;
    const int64_t step_ns = frame.timestamp_ns - t.frame.timestamp_ns;
    if (step_ns <= 0 || step_ns * 1e-9 > topt.max_step_s) {
      if (step_ns > 0) {
        spdlog::debug("track: object {} ends: {:.3f} s since its last frame", t.object_id,
                      step_ns * 1e-9);
        ct.ended.push_back({t.object_id, "step_limit",
                            std::to_string(step_ns * 1e-9) + " s since its last frame"});
        it = ct.tracks.erase(it);
      } else {
        ++it;  // an older frame than the track's: left alone
      }
      continue;
    }
    if (out.current.empty()) out.current = MakeTrackFrame(frame.image, frame.timestamp_ns, topt);
    // The constant-velocity prior, when the object was last seen on the track's own frame.
    t.motion = ImageMotion();
    if (auto f = ct.followed.find(t.object_id);
        f != ct.followed.end() && f->second.motion.known &&
        f->second.motion.ns == t.frame.timestamp_ns) {
      t.motion = f->second.motion;
    }
    TrackPrediction& p = out.by_object[t.object_id];
    p = PredictTrack(t, out.current, camera, frame.image.cols, frame.image.rows, topt, &normalised);
    if (p.geometry_ok && topt.guided_augment_min_track_scale > 0.0) {
      // The motion from the track's last frame to this one, at the region's centre.
      const Homography motion = p.frame_from_teach * t.frame_from_teach.inv();
      const double step =
          LinearScale(motion, Centroid(Apply(t.frame_from_teach, t.teach_gesture_undistorted)));
      if (std::isfinite(step) && step > 0.0) {
        auto [m, inserted] = ct.motion_scale.try_emplace(t.object_id, 1.0);
        m->second *= step;
      }
    }
    ++it;
  }
  out.ms = MsSince(tt);
  return out;
}

bool TrackManager::SkipReacquisition(CameraTracks& ct, const TrackPredictions& predictions) const {
  const TrackOptions& topt = options_.track;
  ++ct.frames;
  if (topt.reacquire_every_n > 1 && !predictions.by_object.empty() &&
      ct.frames % topt.reacquire_every_n != 0) {
    // Not while a track is bridged: its appearance no longer matches the verified one.
    return std::all_of(predictions.by_object.begin(), predictions.by_object.end(),
                       [](const auto& p) { return p.second.ok && !p.second.bridged; });
  }
  return false;
}

std::vector<int64_t> TrackManager::FollowedIds(const CameraTracks& ct, int64_t now_ns) const {
  std::vector<int64_t> ids;
  for (const auto& [id, t] : ct.tracks) ids.push_back(id);
  for (const auto& [id, f] : ct.followed) {
    const double age_s = (now_ns - f.ns) * 1e-9;
    if (age_s >= 0 && age_s <= options_.track.max_gap_s) ids.push_back(id);
  }
  return ids;
}

std::vector<Detection> TrackManager::Update(
    CameraTracks& ct, const Frame& frame, const CameraCalibration& camera,
    const std::vector<Detection>& detections, TrackPredictions& predictions,
    const std::map<int64_t, Polygon>& teach_gestures) const {
  const TrackOptions& topt = options_.track;
  // An object not reacquired is reported from its track while the failure test accepts it,
  // unless the region is another object's verified detection; every other track ends.
  std::vector<Detection> tracked;
  for (auto& [id, p] : predictions.by_object) {
    const bool reacquired =
        std::any_of(detections.begin(), detections.end(),
                    [id = id](const Detection& d) { return d.object_id == id; });
    if (reacquired) continue;
    auto it = ct.tracks.find(id);
    if (it == ct.tracks.end()) continue;
    bool ok = p.ok;
    if (ok) {
      for (const Detection& d : detections) {
        if (HullIoU(d.polygon, p.polygon) >= options_.reasoning.overlap_iou) {
          ok = false;
          p.check = "other_object";
          p.reason = "the region is object " + std::to_string(d.object_id) + "'s detection";
        }
      }
    }
    if (!ok) {
      spdlog::debug("track: object {} lost ({}): {}", id, p.check, p.reason);
      ct.ended.push_back({id, p.check, p.reason});
      ct.tracks.erase(it);
      continue;
    }
    if (p.bridged) {
      spdlog::debug(
          "track: object {} bridged on the frame at {} ns: appearance NCC {:.2f} ({}), "
          "{:.2f} against the previous frame, {} of {} ring corners move with it{}",
          id, frame.timestamp_ns, p.ncc, p.photometric, p.ncc_previous, p.ring_moving_with,
          p.ring_aged, p.normalised ? "; tracked on the contrast-normalised frames" : "");
    }
    AdvanceTrack(&it->second, p, predictions.current, topt);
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
  ct.ClearPending();
  for (const Detection& d : detections) {  // all verified: tracked results are in `tracked`
    // The chain's identity (TrackOptions::min_seed_confidence), from the object's track or a
    // chain followed within max_gap_s.
    TrackIdentity identity;
    bool continuing = false;
    if (auto prior = ct.tracks.find(d.object_id); prior != ct.tracks.end()) {
      continuing = true;
      identity = prior->second.identity;
      ct.tracks.erase(prior);
    } else if (auto f = ct.followed.find(d.object_id); f != ct.followed.end()) {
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
      spdlog::debug(
          "track: object {} not tracked: a first sight of confidence {:.3f} with {} "
          "inliers (a track starts at {} and {})",
          d.object_id, d.confidence, d.num_inliers, topt.min_seed_confidence,
          topt.min_seed_inliers);
      continue;
    }
    CameraTracks::PendingSeed& p = ct.pending[d.object_id];
    p.frame_from_teach = d.frame_from_teach;
    p.teach_gesture_undistorted =
        teach_gestures.count(d.object_id) ? teach_gestures.at(d.object_id) : Polygon();
    p.confidence = d.confidence;
    p.identity = identity;
    p.ring.clear();
    if (auto pr = predictions.by_object.find(d.object_id);
        pr != predictions.by_object.end() && pr->second.geometry_ok) {
      // Each ring corner keeps its offset from where the predicted motion put it: the
      // verification's correction of the region is not motion of the ring.
      const Homography correction = d.frame_from_teach.inv() * pr->second.frame_from_teach;
      p.ring = pr->second.ring;
      for (RingPoint& r : p.ring) {
        for (cv::Point2d& anchor : r.teach) anchor = Apply(correction, anchor);
      }
    }
  }
  // Stamped with the last frame each was carried to (a track left alone on an older frame
  // keeps its own time), never moved back.
  auto stamp = [&](int64_t id, int64_t ns, const TrackIdentity& identity) {
    CameraTracks::Followed& f = ct.followed[id];
    if (ns >= f.ns) {
      f.ns = ns;
      f.identity = identity;
    }
  };
  // Where each object was located on this frame, tracked or verified: the motion prior.
  for (const Detection& d : tracked) {
    ObserveRegion(&ct.followed[d.object_id].motion, d.polygon, frame.timestamp_ns, topt);
  }
  for (const Detection& d : detections) {
    if (ct.pending.count(d.object_id)) {
      ObserveRegion(&ct.followed[d.object_id].motion, d.polygon, frame.timestamp_ns, topt);
    }
  }
  for (const auto& [id, t] : ct.tracks) stamp(id, t.frame.timestamp_ns, t.identity);
  for (const auto& [id, p] : ct.pending) stamp(id, frame.timestamp_ns, p.identity);
  // Pruned past the window, and when far in this frame's future (the camera's clock was reset).
  for (auto it = ct.followed.begin(); it != ct.followed.end();) {
    const double age_s = (frame.timestamp_ns - it->second.ns) * 1e-9;
    it = age_s > topt.max_gap_s || age_s < -topt.max_gap_s ? ct.followed.erase(it) : std::next(it);
  }
  LimitTrackFrames(&ct.tracks, predictions.current.grey.data, &ct.ended);
  if (!ct.pending.empty()) {
    ct.pending_ns = frame.timestamp_ns;
    ct.pending_camera = camera;
    if (!predictions.current.empty()) {
      ct.pending_frame = predictions.current;
      // Only a backend that seeds from the frame itself keeps it; else the request's image is freed.
      if (!BackendFor(topt.method).SeedsFromImage()) ct.pending_frame.image.release();
    } else {
      ct.pending_image = frame.image.clone();
    }
  }
  return tracked;
}

}  // namespace reacq
