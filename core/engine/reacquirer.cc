#include "core/engine/reacquirer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>

#include <spdlog/spdlog.h>

#include "core/common/text.h"
#include "core/engine/growth_policy.h"
#include "core/engine/matching_stages.h"
#include "core/engine/verification.h"
#include "core/features/features.h"
#include "core/geometry/homography.h"
#include "core/tracking/track.h"

namespace reacq {

namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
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

IndexOptions IndexOptionsFor(const EngineOptions& options) {
  IndexOptions o = options.index;
  o.exhaustive = options.matcher == "exhaustive";
  o.seed = options.ransac.seed;
  return o;
}

}  // namespace

Reacquirer::Reacquirer(const EngineOptions& options, ObjectStore* store)
    : options_(options), store_(store), registry_(IndexOptionsFor(options)), tracks_(options_) {}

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
  registry_.ReserveObjectId(*next_id - 1);
  registry_.index().BeginBulkLoad();  // the tree is trained once, for the whole database
  for (Object& o : *objects) {
    auto entry = std::make_unique<ObjectRegistry::Entry>();
    for (const View& v : o.views) registry_.index().AddView(o.id, v.id, v.descriptors);
    registry_.ReserveObjectId(o.id);
    const int64_t id = o.id;
    entry->object = std::move(o);
    registry_.entries()[id] = std::move(entry);
  }
  registry_.index().EndBulkLoad();
  StatusOr<std::vector<CameraRecord>> cameras = store_->LoadCameras();
  if (!cameras.ok()) return cameras.status();
  for (CameraRecord& c : *cameras) cameras_[c.camera_id] = c.calibration;
  return Status::Ok();
}

Status Reacquirer::RegisterCamera(const std::string& camera_id,
                                  const CameraCalibration& calibration) {
  REACQ_RETURN_IF_ERROR(calibration.Check());
  {
    std::shared_lock lock(mutex_);
    const auto it = cameras_.find(camera_id);
    // Frames may carry their camera's calibration every time: only a change is written.
    if (it != cameras_.end() && SameCalibration(it->second, calibration)) return Status::Ok();
  }
  // Durable first (the store's own lock orders two registrations of one camera), then memory.
  if (store_) REACQ_RETURN_IF_ERROR(store_->SaveCamera(camera_id, calibration));
  std::unique_lock lock(mutex_);
  cameras_[camera_id] = calibration;
  return Status::Ok();
}

void Reacquirer::ApplyExternalCamera(const std::string& camera_id,
                                     const CameraCalibration& calibration) {
  if (!calibration.Check().ok()) return;
  std::unique_lock lock(mutex_);
  cameras_[camera_id] = calibration;
}

std::optional<CameraCalibration> Reacquirer::CameraCalibrationOf(
    const std::string& camera_id) const {
  std::shared_lock lock(mutex_);
  const auto it = cameras_.find(camera_id);
  if (it == cameras_.end()) return std::nullopt;
  return it->second;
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

  View view = CutView(frame, selected, camera);
  view.from_user = true;
  view.gesture = gesture;
  view.teach_gesture_undistorted = UndistortPoints(camera, gesture);

  const std::string lower = Lower(name);
  ObjectRegistry::Entry* existing = nullptr;
  for (auto& [id, e] : registry_.entries()) {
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
    registry_.index().AddView(o.id, view.id, view.descriptors);
    o.views.push_back(std::move(view));
    registry_.MarkViewAdded(existing, frame.camera_id, frame.timestamp_ns);
    result.object_id = o.id;
    result.view_id = o.views.back().id;
    result.num_views = static_cast<int>(o.views.size());
    result.name = o.name;
    spdlog::info("teach: added user view {} to object {} '{}' ({} keypoints)", result.view_id, o.id,
                 o.name, result.num_keypoints);
    return result;
  }
  if (existing != nullptr) {
    return AlreadyExists("an object named '" + existing->object.name + "' already exists (id " +
                         std::to_string(existing->object.id) + ")");
  }
  int64_t new_id = registry_.next_object_id();
  if (store_) {
    StatusOr<int64_t> id = store_->NewObjectId(registry_.next_object_id());
    if (!id.ok()) return id.status();
    if (registry_.Find(*id) != nullptr) {
      return Internal("the store handed out object id " + std::to_string(*id) + ", already in use");
    }
    new_id = *id;
  }
  auto entry = std::make_unique<ObjectRegistry::Entry>();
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
  registry_.ReserveObjectId(o.id);
  registry_.index().AddView(o.id, o.views[0].id, o.views[0].descriptors);
  registry_.MarkViewAdded(entry.get(), frame.camera_id, frame.timestamp_ns);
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
  registry_.entries()[o.id] = std::move(entry);
  lock.unlock();
  tracks_.SeedTeach(frame, camera, result.object_id, teach_gesture, trackable_only);
  return result;
}

// Detect runs the stages in this order (docs/ARCHITECTURE.md, "One frame through Detect"):
//   1. tracks: the camera's state is held; its tracks predict this frame (TrackManager::Predict)
//   2. frame features (ExtractFeatures), unless reacquire_every_n skips reacquisition
//   3. global matching, each candidate view verified (MatchGlobally, Verifier)
//   4. guided matching near the tracks (MatchNearTracks, Verifier)
//   5. multiple-view reasoning: one detection per object, then the exclusivity rule
//      (ReasonOverViews, ResolveOverlaps)
//   6. tracks: tracked results for the objects not reacquired, seeds for the next frame
//      (TrackManager::Update)
//   7. growth: each reacquired detection's last-seen record, and the view it may add
//      (ObjectRegistry::RecordSighting, ProposeView, ObjectRegistry::AddView), then the
//      frame's static-scene keyframe (RecordStaticKeyframe)
StatusOr<DetectResult> Reacquirer::Detect(const Frame& frame) {
  REACQ_RETURN_IF_ERROR(CheckFrame(frame));
  if (frame.calibration) {
    // The frame's calibration is used for it whatever the store says: a database that is down
    // does not stop detection (memory has it; the store gets the camera's next change).
    REACQ_RETURN_IF_ERROR(frame.calibration->Check());
    if (Status saved = RegisterCamera(frame.camera_id, *frame.calibration); !saved.ok()) {
      spdlog::warn("camera {}: the frame's calibration is not saved: {}", frame.camera_id,
                   saved.ToString());
      std::unique_lock lock(mutex_);
      cameras_[frame.camera_id] = *frame.calibration;
    }
  }
  DetectResult result;

  // 1. The camera's state, held for the whole frame, and its tracks' predictions.
  TrackManager::Session session = tracks_.Open(frame.camera_id, frame.image);
  CameraTracks* ct = session.state;
  CameraCalibration camera;
  {
    std::shared_lock lock(mutex_);
    if (auto it = cameras_.find(frame.camera_id); it != cameras_.end()) camera = it->second;
  }
  TrackPredictions predictions;
  if (ct) {
    predictions = tracks_.Predict(*ct, frame, camera);
    result.track_ms = predictions.ms;
  }
  const bool skip = ct && tracks_.SkipReacquisition(*ct, predictions);
  result.reacquisition_skipped = skip;

  // 2. Frame features.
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

  // 3-5. Global and guided matching, verified, reasoned over into one detection per object.
  std::vector<ViewHypothesis> hypotheses;
  std::vector<Detection> detections;
  std::map<int64_t, Detection> global_of_guided;
  std::map<int64_t, Polygon> teach_gestures;  // of the objects whose tracks are (re)seeded
  if (!skip) {
    std::shared_lock lock(mutex_);
    const std::vector<cv::Point2d> frame_undistorted = UndistortPoints(camera, features.points);
    const Verifier verify(features, frame_undistorted, camera, options_);
    const std::vector<int64_t> followed =
        ct ? tracks_.FollowedIds(*ct, frame.timestamp_ns) : std::vector<int64_t>();
    GlobalMatchStats global_stats;
    std::vector<std::optional<ViewHypothesis>> global =
        MatchGlobally(registry_, features, followed, verify, options_, &global_stats);
    result.index_ms = global_stats.index.query_ms;
    result.rematch_ms = global_stats.index.rematch_ms;
    result.verify_ms = global_stats.verify_ms;
    result.index_shortlisted = global_stats.index.shortlisted;
    result.index_rematched = global_stats.index.rematched;
    result.views_verified = global_stats.candidates;
    std::vector<std::optional<ViewHypothesis>> guided = MatchNearTracks(
        registry_, predictions.by_object, features, frame_undistorted, verify, options_);
    detections = ReasonOverViews(registry_, std::move(global), std::move(guided),
                                 options_.reasoning, &hypotheses, &global_of_guided);
    if (ct) {
      for (const Detection& d : detections) {
        teach_gestures[d.object_id] =
            registry_.Find(d.object_id)->views[0].teach_gesture_undistorted;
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

  // 6. Tracks: a verified detection re-seeds its object's track; an object not reacquired is
  // reported from its track while the failure test accepts it.
  if (ct) {
    std::vector<Detection> tracked =
        tracks_.Update(*ct, frame, camera, detections, predictions, teach_gestures);
    if (!tracked.empty()) {
      std::shared_lock lock(mutex_);
      for (Detection& d : tracked) {
        const Object* o = registry_.Find(d.object_id);
        if (o == nullptr) {
          ct->tracks.erase(d.object_id);
          ct->ended.push_back({d.object_id, "object_removed", "the object was deleted"});
          continue;
        }
        d.name = o->name;
        detections.push_back(std::move(d));
      }
    }
    std::stable_sort(
        detections.begin(), detections.end(),
        [](const Detection& a, const Detection& b) { return a.confidence > b.confidence; });
  }

  // 7. Bookkeeping and growth change the models: exclusive lock. Objects may have been removed
  // or changed since the shared section; everything is looked up again by id. Tracked results
  // are reported only: they neither update last-seen nor add views.
  std::unique_lock lock(mutex_);
  registry_.CountFrame(frame.camera_id);
  std::vector<LastSeenUpdate> last_seen_updates;  // written together (one commit) after the loop
  GrowthContext growth{&frame, &camera, &features, &hypotheses, &predictions.by_object, ct};
  for (const Detection& d : detections) {
    if (d.source != DetectionSource::kReacquired) continue;
    // A view inherits its region for good: on the guided route over a track's long step it is cut
    // where the same view's global verification puts the object, when there is one
    // (kGuidedLongStepS, ReasonOverViews).
    auto g = global_of_guided.find(d.object_id);
    auto p = predictions.by_object.find(d.object_id);
    const bool long_step = p != predictions.by_object.end() && p->second.step_s > kGuidedLongStepS;
    const Detection& cut_from = g != global_of_guided.end() && long_step ? g->second : d;
    ObjectRegistry::Entry* entry = registry_.FindEntry(d.object_id);
    if (entry == nullptr ||
        !registry_.RecordSighting(entry, d, frame, camera, store_ ? &last_seen_updates : nullptr)) {
      continue;
    }
    const Object& o = entry->object;
    std::optional<ProposedView> proposed =
        ProposeView(o, cut_from, registry_.FramesSinceLastView(*entry, frame.camera_id, frame.timestamp_ns), growth, options_);
    if (!proposed) continue;
    const int64_t view_id = proposed->view.id;
    const int num_keypoints = proposed->view.num_keypoints();
    const double scale = proposed->view.scale_to_teach;
    int64_t replaced = 0;
    if (!registry_.AddView(store_, entry, std::move(proposed->view), proposed->replace_view_index,
                           &replaced)) {
      continue;
    }
    spdlog::info("augment: object {} '{}' +view {} ({} keypoints, scale {:.2f} to teach; {})", o.id,
                 o.name, view_id, num_keypoints, scale, proposed->reason);
    registry_.MarkViewAdded(entry, frame.camera_id, frame.timestamp_ns);
    ViewAddedOnCamera(ct, o.id);
    result.views_added.push_back(
        ViewAdded{o.id, view_id, replaced, scale, proposed->reason, d.guided, cut_from.polygon});
  }
  ObjectRegistry::CommitSightings(store_, last_seen_updates);
  if (!skip) RecordStaticKeyframe(ct, frame, detections, std::move(features), options_);
  {
    std::vector<ReportedRegion> reported;
    for (const Detection& d : detections) reported.push_back({d.object_id, d.polygon});
    std::lock_guard<std::mutex> reported_lock(reported_mutex_);
    last_reported_[frame.camera_id] = std::move(reported);
  }
  if (ct) {
    result.tracks_ended = ct->ended;
    result.track_states = TrackManager::States(*ct, frame.timestamp_ns);
  }
  result.detections = detections;
  return result;
}

std::vector<ObjectSummary> Reacquirer::ListObjects() const {
  std::shared_lock lock(mutex_);
  std::vector<ObjectSummary> out;
  for (const auto& [id, e] : registry_.entries())
    out.push_back(Summarise(e->object, options_.min_model_keypoints));
  return out;
}

StatusOr<Object> Reacquirer::GetObject(int64_t id) const {
  std::shared_lock lock(mutex_);
  auto it = registry_.entries().find(id);
  if (it == registry_.entries().end()) return NotFound("no object with id " + std::to_string(id));
  return it->second->object;
}

StatusOr<ObjectSummary> Reacquirer::GetSummary(int64_t id) const {
  std::shared_lock lock(mutex_);
  auto it = registry_.entries().find(id);
  if (it == registry_.entries().end()) return NotFound("no object with id " + std::to_string(id));
  return Summarise(it->second->object, options_.min_model_keypoints);
}

StatusOr<ObjectSummary> Reacquirer::QueryByName(const std::string& raw_name) const {
  const std::string name = Trim(raw_name);
  if (name.empty()) return InvalidArgument("object name is empty");
  std::shared_lock lock(mutex_);
  for (const auto& [id, e] : registry_.entries()) {
    if (e->object.name == name) return Summarise(e->object, options_.min_model_keypoints);
  }
  const std::string lower = Lower(name);
  for (const auto& [id, e] : registry_.entries()) {
    if (Lower(e->object.name) == lower) return Summarise(e->object, options_.min_model_keypoints);
  }
  std::vector<std::pair<int, std::string>> scored;
  for (const auto& [id, e] : registry_.entries()) {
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
  auto it = registry_.entries().find(id);
  if (it == registry_.entries().end()) return NotFound("no object with id " + std::to_string(id));
  for (const auto& [other, e] : registry_.entries()) {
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
  auto it = registry_.entries().find(id);
  if (it == registry_.entries().end()) return NotFound("no object with id " + std::to_string(id));
  if (store_) REACQ_RETURN_IF_ERROR(store_->DeleteObject(id));
  spdlog::info("delete: object {} '{}'", id, it->second->object.name);
  registry_.index().RemoveObject(id);
  registry_.entries().erase(it);
  return Status::Ok();
}

int Reacquirer::num_objects() const {
  std::shared_lock lock(mutex_);
  return static_cast<int>(registry_.entries().size());
}

int Reacquirer::num_views() const {
  std::shared_lock lock(mutex_);
  int n = 0;
  for (const auto& [id, e] : registry_.entries()) n += static_cast<int>(e->object.views.size());
  return n;
}

// ---- Changes another server made to a shared store ------------------------------------------

void Reacquirer::ApplyExternalObject(Object object) {
  std::unique_lock lock(mutex_);
  const int64_t id = object.id;
  auto it = registry_.entries().find(id);
  if (it != registry_.entries().end()) {
    registry_.index().RemoveObject(id);
    // What this server saw most recently stays (the store merges last-seen records by time).
    const Object& old = it->second->object;
    if (old.last_seen &&
        (!object.last_seen || object.last_seen->timestamp_ns < old.last_seen->timestamp_ns)) {
      object.last_seen = old.last_seen;
    }
  }
  auto entry = std::make_unique<ObjectRegistry::Entry>();
  entry->last_view_counter = registry_.detect_counter();  // no camera of this server gave it
  for (const View& v : object.views) registry_.index().AddView(id, v.id, v.descriptors);
  for (const View& v : object.views) object.next_view_id = std::max(object.next_view_id, v.id + 1);
  registry_.ReserveObjectId(id);
  spdlog::info("sync: object {} '{}' ({} views) from another server", id, object.name,
               object.views.size());
  entry->object = std::move(object);
  registry_.entries()[id] = std::move(entry);
}

Status Reacquirer::ApplyExternalView(int64_t object_id, View view, int64_t replaced_view_id) {
  std::unique_lock lock(mutex_);
  auto it = registry_.entries().find(object_id);
  if (it == registry_.entries().end())
    return NotFound("no object with id " + std::to_string(object_id));
  Object& o = it->second->object;
  if (replaced_view_id > 0) {
    for (size_t k = 1; k < o.views.size(); ++k) {  // never the teach view
      if (o.views[k].id == replaced_view_id) {
        registry_.index().RemoveView(object_id, replaced_view_id);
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
  registry_.index().AddView(object_id, view.id, view.descriptors);
  o.views.push_back(std::move(view));
  it->second->last_view_counter = registry_.detect_counter();
  it->second->last_view_camera.reset();  // no camera of this server gave it
  return Status::Ok();
}

Status Reacquirer::ApplyExternalRemoveView(int64_t object_id, int64_t view_id) {
  std::unique_lock lock(mutex_);
  auto it = registry_.entries().find(object_id);
  if (it == registry_.entries().end())
    return NotFound("no object with id " + std::to_string(object_id));
  Object& o = it->second->object;
  for (size_t k = 1; k < o.views.size(); ++k) {
    if (o.views[k].id == view_id) {
      registry_.index().RemoveView(object_id, view_id);
      o.views.erase(o.views.begin() + static_cast<long>(k));
      break;
    }
  }
  return Status::Ok();
}

Status Reacquirer::ApplyExternalRename(int64_t object_id, const std::string& new_name) {
  std::unique_lock lock(mutex_);
  auto it = registry_.entries().find(object_id);
  if (it == registry_.entries().end())
    return NotFound("no object with id " + std::to_string(object_id));
  if (it->second->object.name != new_name) {
    spdlog::info("sync: object {} '{}' renamed '{}' by another server", object_id,
                 it->second->object.name, new_name);
    it->second->object.name = new_name;
  }
  return Status::Ok();
}

void Reacquirer::ApplyExternalDelete(int64_t object_id) {
  std::unique_lock lock(mutex_);
  auto it = registry_.entries().find(object_id);
  if (it == registry_.entries().end()) return;
  spdlog::info("sync: object {} '{}' deleted by another server", object_id,
               it->second->object.name);
  registry_.index().RemoveObject(object_id);
  registry_.entries().erase(it);
}

int64_t Reacquirer::num_keypoints() const {
  std::shared_lock lock(mutex_);
  int64_t n = 0;
  for (const auto& [id, e] : registry_.entries()) {
    for (const View& v : e->object.views) n += v.num_keypoints();
  }
  return n;
}

}  // namespace reacq
