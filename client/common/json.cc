#include "client/common/json.h"

namespace reacq::client {

using json = nlohmann::json;

json PolygonJson(const v1::Polygon& polygon) {
  json points = json::array();
  for (const v1::Point2& p : polygon.points()) points.push_back({p.x(), p.y()});
  return points;
}

json PoseJson(const v1::Pose& p) {
  return {{"x_m", p.x_m()},
          {"y_m", p.y_m()},
          {"z_m", p.z_m()},
          {"roll_rad", p.roll_rad()},
          {"pitch_rad", p.pitch_rad()},
          {"yaw_rad", p.yaw_rad()}};
}

json ObjectJson(const v1::ObjectInfo& object) {
  json j = {{"id", object.id()},
            {"name", object.name()},
            {"views", object.num_views()},
            {"num_keypoints", object.num_keypoints()},
            {"trackable_only", object.trackable_only()},
            {"created_ns", object.created_ns()}};
  if (object.has_last_seen()) {
    const v1::LastSeen& s = object.last_seen();
    j["last_seen"] = {{"timestamp_ns", s.timestamp_ns()},
                      {"camera_id", s.camera_id()},
                      {"polygon", PolygonJson(s.polygon())},
                      {"confidence", s.confidence()},
                      {"view_id", s.view_id()}};
    if (s.has_robot_pose()) j["last_seen"]["robot_pose"] = PoseJson(s.robot_pose());
  } else {
    j["last_seen"] = nullptr;
  }
  if (object.has_world()) {
    const v1::WorldEstimate& w = object.world();
    j["world"] = {
        {"x_m", w.x_m()}, {"y_m", w.y_m()}, {"z_m", w.z_m()}, {"heading_rad", w.heading_rad()}};
  } else {
    j["world"] = nullptr;
  }
  if (object.views_size() > 0) {
    json views = json::array();
    for (const v1::ViewInfo& v : object.views()) {
      json view = {{"id", v.id()},
                   {"timestamp_ns", v.timestamp_ns()},
                   {"camera_id", v.camera_id()},
                   {"from_user", v.from_user()},
                   {"num_keypoints", v.num_keypoints()},
                   {"scale_to_teach", v.scale_to_teach()},
                   {"gesture", PolygonJson(v.gesture())},
                   {"image_width", v.image_width()},
                   {"image_height", v.image_height()}};
      if (v.has_robot_pose()) view["robot_pose"] = PoseJson(v.robot_pose());
      views.push_back(view);
    }
    j["view_list"] = views;
  }
  return j;
}

json DetectionJson(const v1::Detection& d) {
  json h = json::array();
  for (double m : d.frame_from_teach().m()) h.push_back(m);
  json hv = json::array();
  for (double m : d.frame_from_view().m()) hv.push_back(m);
  return {{"id", d.object_id()},
          {"object_id", d.object_id()},
          {"name", d.name()},
          {"confidence", d.confidence()},
          {"source", d.source() == v1::TRACKED ? "tracked" : "reacquired"},
          {"bridged", d.bridged()},
          {"polygon", PolygonJson(d.polygon())},
          {"homography", h},
          {"frame_from_view", hv},
          {"view_id", d.view_id()},
          {"num_inliers", d.num_inliers()},
          {"num_matches", d.num_matches()}};
}

json ViewAddedJson(const v1::ViewAdded& v) {
  return {{"object_id", v.object_id()},
          {"name", v.name()},
          {"view_id", v.view_id()},
          {"replaced_view_id", v.replaced_view_id()},
          {"scale_to_teach", v.scale_to_teach()},
          {"reason", v.reason()}};
}

json DetectResponseJson(const v1::DetectResponse& r) {
  json detections = json::array();
  for (const v1::Detection& d : r.detections()) detections.push_back(DetectionJson(d));
  json added = json::array();
  for (const v1::ViewAdded& v : r.views_added()) added.push_back(ViewAddedJson(v));
  return {{"frame_id", r.frame_id()},
          {"camera_id", r.camera_id()},
          {"sequence", r.sequence()},
          {"timestamp_ns", r.timestamp_ns()},
          {"width", r.image_width()},
          {"height", r.image_height()},
          {"num_frame_features", r.num_frame_features()},
          {"processing_ms", r.processing_ms()},
          {"frames_dropped", r.frames_dropped()},
          {"detections", detections},
          {"views_added", added}};
}

json ServerInfoJson(const v1::ServerInfo& info) {
  json parameters = json::object();
  for (const v1::EngineParameter& p : info.engine_parameters()) {
    parameters[p.name()] = {
        {"value", p.value()}, {"default", p.default_value()}, {"description", p.description()}};
  }
  const v1::ServerLimits& l = info.limits();
  return {{"version", info.version()},
          {"api", info.api()},
          {"store", info.store()},
          {"num_objects", info.num_objects()},
          {"num_views", info.num_views()},
          {"active_detect_streams", info.active_detect_streams()},
          {"active_watch_streams", info.active_watch_streams()},
          {"frames_processed", info.frames_processed()},
          {"frames_dropped", info.frames_dropped()},
          {"started_ns", info.started_ns()},
          {"limits",
           {{"max_detect_streams", l.max_detect_streams()},
            {"max_watch_streams", l.max_watch_streams()},
            {"queue_depth", l.queue_depth()},
            {"max_image_width", l.max_image_width()},
            {"max_image_height", l.max_image_height()},
            {"max_message_bytes", l.max_message_bytes()},
            {"frame_cache_per_camera", l.frame_cache_per_camera()},
            {"workers", l.workers()}}},
          {"engine_parameters", parameters}};
}

}  // namespace reacq::client
