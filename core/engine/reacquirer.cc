#include "core/engine/reacquirer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>

#include <opencv2/core/utility.hpp>
#include <spdlog/spdlog.h>

#include "core/augmentation/augmentation.h"
#include "core/features/features.h"
#include "core/geometry/homography.h"
#include "core/matching/matcher.h"

namespace reacq {

// One object in memory, with what matching needs precomputed.
struct Reacquirer::Entry {
  Object object;
  int64_t last_view_counter = 0;    // detect_counter_ when a view was last added
};

namespace {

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

ObjectSummary Summarise(const Object& o) {
  ObjectSummary s;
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
  if (static_cast<int>(inside.size()) < options_.min_model_keypoints) {
    return FailedPrecondition("the gesture holds " + std::to_string(inside.size()) +
                              " keypoint(s); a model needs at least " +
                              std::to_string(options_.min_model_keypoints) +
                              " (circle a larger or more textured region)");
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
    existing->last_view_counter = detect_counter_;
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
  auto entry = std::make_unique<Entry>();
  Object& o = entry->object;
  o.id = next_object_id_;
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
  ++next_object_id_;
  index_->AddView(o.id, o.views[0].id, o.views[0].descriptors);
  entry->last_view_counter = detect_counter_;
  result.object_id = o.id;
  result.view_id = o.views[0].id;
  result.num_views = 1;
  spdlog::info("teach: object {} '{}' from camera '{}' ({} keypoints)", o.id, o.name,
               o.views[0].camera_id, result.num_keypoints);
  objects_[o.id] = std::move(entry);
  return result;
}

StatusOr<DetectResult> Reacquirer::Detect(const Frame& frame) {
  REACQ_RETURN_IF_ERROR(CheckFrame(frame));
  if (frame.calibration) REACQ_RETURN_IF_ERROR(RegisterCamera(frame.camera_id, *frame.calibration));
  DetectResult result;
  const auto t0 = std::chrono::steady_clock::now();
  StatusOr<FeatureSet> features_or = ExtractFeatures(frame.image, options_.features);
  if (!features_or.ok()) return features_or.status();
  const FeatureSet& features = *features_or;
  result.num_frame_features = features.size();
  result.extract_ms = MsSince(t0);
  const auto t1 = std::chrono::steady_clock::now();

  std::vector<ViewHypothesis> hypotheses;
  std::vector<Detection> detections;
  {
    std::shared_lock lock(mutex_);
    CameraCalibration camera;
    if (auto it = cameras_.find(frame.camera_id); it != cameras_.end()) camera = it->second;
    const std::vector<cv::Point2d> frame_undistorted = UndistortPoints(camera, features.points);

    // One pass over the shared index gives every view's correspondences; RANSAC runs only on
    // views with enough of them, in parallel, each with the same seed (deterministic).
    std::vector<ViewMatches> candidates =
        index_->Match(features.descriptors, options_.matching, options_.min_correspondences);
    std::vector<std::optional<ViewHypothesis>> results(candidates.size());
    cv::parallel_for_(cv::Range(0, static_cast<int>(candidates.size())), [&](const cv::Range& r) {
      std::vector<cv::Point2d> vp, fu, fd;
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
        const View& view = o.views[vi];
        // Inliers are a subset of the correspondences and the confidence grows with them, so a
        // view whose correspondences could not reach t_c even if all were inliers is skipped.
        if (Confidence(static_cast<int>(vm.correspondences.size()), view.num_keypoints(),
                       options_.confidence.alpha,
                       options_.confidence.max_view_size) < options_.confidence.t_c) {
          continue;
        }
        vp.clear();
        fu.clear();
        fd.clear();
        for (const Correspondence& c : vm.correspondences) {
          vp.push_back(view.points_undistorted[c.view_index]);
          fu.push_back(frame_undistorted[c.frame_index]);
          fd.push_back(features.points[c.frame_index]);
        }
        RansacReport rep = EstimateHomographyRansac(vp, fu, fd, camera, options_.ransac);
        if (!rep.success) continue;
        const double c = Confidence(rep.num_inliers, view.num_keypoints(),
                                    options_.confidence.alpha, options_.confidence.max_view_size);
        if (c < options_.confidence.t_c) continue;
        const std::string why =
            HomographyDegeneracy(rep.frame_from_view, view.teach_gesture_undistorted,
                                 features.image_width, features.image_height,
                                 options_.reasoning.sanity);
        if (!why.empty()) {
          spdlog::debug("detect: object {} view {} rejected: {}", o.id, view.id, why);
          continue;
        }
        ViewHypothesis h;
        h.object_id = o.id;
        h.view_index = vi;
        h.view_id = view.id;
        h.frame_from_view = rep.frame_from_view;
        h.confidence = c;
        h.num_inliers = rep.num_inliers;
        h.num_matches = static_cast<int>(vm.correspondences.size());
        h.polygon =
            DistortPoints(camera, Apply(rep.frame_from_view, view.teach_gesture_undistorted));
        results[ci] = std::move(h);
      }
    });
    for (auto& h : results) {
      if (h) hypotheses.push_back(std::move(*h));
    }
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
      detections.push_back(std::move(d));
    }
  }
  detections = ResolveOverlaps(std::move(detections), options_.reasoning);
  result.match_ms = MsSince(t1);

  // Bookkeeping and augmentation change the models: exclusive lock. Objects may have been removed
  // or changed since the shared section; everything is looked up again by id.
  std::unique_lock lock(mutex_);
  ++detect_counter_;
  CameraCalibration camera;
  if (auto it = cameras_.find(frame.camera_id); it != cameras_.end()) camera = it->second;
  // The frame's last-seen records are written together (one commit) after the loop.
  std::vector<LastSeenUpdate> last_seen_updates;
  for (const Detection& d : detections) {
    auto it = objects_.find(d.object_id);
    if (it == objects_.end()) continue;
    Entry& entry = *it->second;
    Object& o = entry.object;
    if (d.view_index >= static_cast<int>(o.views.size()) || o.views[d.view_index].id != d.view_id) {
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
    const AugmentationDecision decision =
        DecideAugmentation(o, matching, *best, frame.robot_pose,
                           detect_counter_ - entry.last_view_counter, options_.augmentation);
    if (!decision.add) {
      spdlog::debug("augment: object {} not augmented: {}", o.id, decision.reason);
      continue;
    }
    // The virtual gesture is the reconstituted polygon; its keypoints are this frame's features
    // inside it.
    const std::vector<int> inside = KeypointsInPolygon(features, d.polygon);
    if (static_cast<int>(inside.size()) < options_.min_model_keypoints) continue;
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
    ViewAdded added{o.id, view.id, replaced, view.scale_to_teach, decision.reason};
    spdlog::info("augment: object {} '{}' +view {} ({} keypoints, scale {:.2f} to teach; {})", o.id,
                 o.name, view.id, view.num_keypoints(), view.scale_to_teach, decision.reason);
    o.views.push_back(std::move(view));
    entry.last_view_counter = detect_counter_;
    result.views_added.push_back(added);
  }
  if (store_ && !last_seen_updates.empty()) {
    Status s = store_->UpdateLastSeenBatch(last_seen_updates);
    if (!s.ok()) {
      spdlog::warn("store: last-seen of {} object(s) not saved: {}", last_seen_updates.size(),
                   s.ToString());
    }
  }
  result.detections = detections;
  return result;
}

std::vector<ObjectSummary> Reacquirer::ListObjects() const {
  std::shared_lock lock(mutex_);
  std::vector<ObjectSummary> out;
  for (const auto& [id, e] : objects_) out.push_back(Summarise(e->object));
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
  return Summarise(it->second->object);
}

StatusOr<ObjectSummary> Reacquirer::QueryByName(const std::string& raw_name) const {
  const std::string name = Trim(raw_name);
  if (name.empty()) return InvalidArgument("object name is empty");
  std::shared_lock lock(mutex_);
  for (const auto& [id, e] : objects_) {
    if (e->object.name == name) return Summarise(e->object);
  }
  const std::string lower = Lower(name);
  for (const auto& [id, e] : objects_) {
    if (Lower(e->object.name) == lower) return Summarise(e->object);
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

int64_t Reacquirer::num_keypoints() const {
  std::shared_lock lock(mutex_);
  int64_t n = 0;
  for (const auto& [id, e] : objects_) {
    for (const View& v : e->object.views) n += v.num_keypoints();
  }
  return n;
}

}  // namespace reacq
