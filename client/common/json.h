// One JSON form of each reacq.v1 message that a client prints: reacqctl --json, reacq-plan
// --json, reacq-stream --json and the tablet's HTTP API all print these shapes, so that the
// same object reads the same in every program (tests/client/json_shape_test.sh compares them).
// The shapes are reacqctl's, which scripts read (stable): numbers are JSON numbers (int64 ids
// and nanosecond times included), a polygon is [[x, y], ...], an absent message is null.
//
// ObjectInfo: {id, name, views (the count), num_keypoints, trackable_only, created_ns,
//              last_seen: {timestamp_ns, camera_id, polygon, confidence, view_id, robot_pose?}
//                         | null,
//              world: {x_m, y_m, z_m, heading_rad} | null,
//              view_list?: [{id, timestamp_ns, camera_id, from_user, num_keypoints,
//                            scale_to_teach, gesture, image_width, image_height, robot_pose?}]
//                          (when the server sent the views: GetObject, QueryByName, Teach)}
#pragma once

#include <nlohmann/json.hpp>

#include "reacq/v1/reacq.pb.h"

namespace reacq::client {

nlohmann::json PolygonJson(const v1::Polygon& polygon);
nlohmann::json PoseJson(const v1::Pose& pose);
nlohmann::json ObjectJson(const v1::ObjectInfo& object);
nlohmann::json DetectionJson(const v1::Detection& detection);
nlohmann::json ViewAddedJson(const v1::ViewAdded& view);
nlohmann::json DetectResponseJson(const v1::DetectResponse& response);
nlohmann::json ServerInfoJson(const v1::ServerInfo& info);

}  // namespace reacq::client
