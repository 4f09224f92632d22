// The unary calls of reacq.v1.Reacquisition (ReacquisitionService's synchronous handlers):
// Teach, QueryByName, ListObjects, GetObject, RenameObject, DeleteObject, RegisterCamera,
// GetServerInfo. Each authorizes first (ServiceState::Authorize); Teach runs on the worker pool.
#include <spdlog/spdlog.h>

#include <future>
#include <string>

#include "server/convert.h"
#include "server/service.h"
#include "server/service_state.h"
#include "server/status_mapping.h"

namespace reacq::server {

grpc::Status ReacquisitionService::Teach(grpc::ServerContext* context,
                                         const v1::TeachRequest* request,
                                         v1::TeachResponse* response) {
  if (grpc::Status denied = state_->Authorize(*context, "Teach"); !denied.ok()) return denied;
  const auto t0 = std::chrono::steady_clock::now();
  auto teach = [&]() -> Status {
    REACQ_RETURN_IF_ERROR(ValidateName(request->name(), "name"));
    std::shared_ptr<const Frame> frame;
    switch (request->source_case()) {
      case v1::TeachRequest::kFrame: {
        StatusOr<Frame> decoded = FrameFromProto(request->frame(), state_->frame_limits, WallClockNs());
        if (!decoded.ok()) return decoded.status();
        frame = std::make_shared<const Frame>(std::move(*decoded));
        break;
      }
      case v1::TeachRequest::kFrameRef: {
        const v1::FrameRef& ref = request->frame_ref();
        StatusOr<std::string> camera = CameraIdFromProto(ref.camera_id(), "frame_ref.camera_id");
        if (!camera.ok()) return camera.status();
        FrameSelector selector;
        switch (ref.selector_case()) {
          case v1::FrameRef::kFrameId:
            selector = {FrameSelector::Kind::kFrameId, static_cast<int64_t>(ref.frame_id())};
            break;
          case v1::FrameRef::kSequence:
            selector = {FrameSelector::Kind::kSequence, static_cast<int64_t>(ref.sequence())};
            break;
          case v1::FrameRef::kTimestampNs:
            selector = {FrameSelector::Kind::kTimestamp, ref.timestamp_ns()};
            break;
          case v1::FrameRef::SELECTOR_NOT_SET:
            break;
        }
        StatusOr<std::shared_ptr<const Frame>> found = state_->cache.Find(*camera, selector);
        if (!found.ok()) {
          return NotFound("frame_ref: " + found.status().message() +
                          (state_->shared_store
                               ? "; frames are cached by the server that received them: in a "
                                 "fleet, send this Teach to the server the camera streams to"
                               : ""));
        }
        frame = *found;
        break;
      }
      case v1::TeachRequest::SOURCE_NOT_SET:
        return InvalidArgument("the request has no frame: set frame (an image) or frame_ref");
    }
    StatusOr<Polygon> gesture = PolygonFromProto(request->gesture(), "gesture");
    if (!gesture.ok()) return gesture.status();
    REACQ_RETURN_IF_ERROR(ValidateGestureOnFrame(*gesture, *frame));
    TeachOptions teach_options;
    teach_options.add_view_to_existing = request->add_view_to_existing();
    if (state_->options.fault_hook) state_->options.fault_hook("teach");
    StatusOr<TeachResult> result =
        state_->engine->Teach(*frame, *gesture, request->name(), teach_options);
    if (!result.ok()) return result.status();
    response->set_view_id(result->view_id);
    response->set_num_keypoints(result->num_keypoints);
    StatusOr<Object> object = state_->engine->GetObject(result->object_id);
    if (object.ok()) {
      ObjectToProto(*object, response->mutable_object(),
                    state_->engine->options().min_model_keypoints);
    } else {  // removed meanwhile by another client: report what was taught
      response->mutable_object()->set_id(result->object_id);
      response->mutable_object()->set_name(result->name);
      response->mutable_object()->set_num_views(result->num_views);
    }
    spdlog::info(
        "teach: object={} name=\"{}\" view={} keypoints={} views={} camera={} source={} "
        "size={}x{} add_view={} peer={} user={} ms={:.1f}",
        result->object_id, result->name, result->view_id, result->num_keypoints, result->num_views,
        frame->camera_id,
        request->source_case() == v1::TeachRequest::kFrame ? "frame" : "frame_ref",
        frame->image.cols, frame->image.rows, request->add_view_to_existing(), context->peer(),
        UserForLog(*context), MsSince(t0));
    return Status::Ok();
  };
  Status status;
  const int limit = state_->options.limits.max_concurrent_teach;
  const int admitted = state_->teaching.fetch_add(1);
  if (admitted >= limit) {
    status = ResourceExhausted("too many concurrent Teach calls: " + std::to_string(admitted) +
                               " running or waiting, the limit is " + std::to_string(limit) +
                               " (--max-concurrent-teach); retry shortly");
  } else {
    // On the worker pool, so that frames and teaches together run at most `workers` SIFT
    // extractions at once; this gRPC thread waits for it.
    std::promise<Status> done;
    std::future<Status> result = done.get_future();
    state_->pool.Post([&] { done.set_value(CatchFaults("teach", teach)); });
    status = result.get();
  }
  --state_->teaching;
  if (!status.ok()) {
    spdlog::warn("teach refused: name=\"{}\" peer={} user={} error=\"{}\"", ForLog(request->name()),
                 context->peer(), UserForLog(*context), ForLog(status.ToString()));
  }
  return ToGrpcStatus(status);
}

grpc::Status ReacquisitionService::QueryByName(grpc::ServerContext* context,
                                               const v1::QueryByNameRequest* request,
                                               v1::ObjectInfo* response) {
  if (grpc::Status denied = state_->Authorize(*context, "QueryByName"); !denied.ok()) return denied;
  Status valid = ValidateName(request->name(), "name");
  if (!valid.ok()) return ToGrpcStatus(valid);
  StatusOr<ObjectSummary> summary = state_->engine->QueryByName(request->name());
  if (!summary.ok()) return ToGrpcStatus(summary.status());
  StatusOr<Object> object = state_->engine->GetObject(summary->id);
  if (object.ok()) {
    ObjectToProto(*object, response, state_->engine->options().min_model_keypoints);
  } else {
    SummaryToProto(*summary, response);
  }
  return grpc::Status::OK;
}

grpc::Status ReacquisitionService::ListObjects(grpc::ServerContext* context,
                                               const v1::ListObjectsRequest* /*request*/,
                                               v1::ListObjectsResponse* response) {
  if (grpc::Status denied = state_->Authorize(*context, "ListObjects"); !denied.ok()) return denied;
  for (const ObjectSummary& s : state_->engine->ListObjects()) {
    SummaryToProto(s, response->add_objects());
  }
  return grpc::Status::OK;
}

namespace {

Status CheckId(int64_t id, const std::string& field) {
  if (id <= 0) {
    return InvalidArgument(field + " is " + std::to_string(id) + (id == 0 ? " (missing)" : "") +
                           "; object ids are positive");
  }
  return Status::Ok();
}

}  // namespace

grpc::Status ReacquisitionService::GetObject(grpc::ServerContext* context,
                                             const v1::GetObjectRequest* request,
                                             v1::ObjectInfo* response) {
  if (grpc::Status denied = state_->Authorize(*context, "GetObject"); !denied.ok()) return denied;
  Status valid = CheckId(request->id(), "id");
  if (!valid.ok()) return ToGrpcStatus(valid);
  StatusOr<Object> object = state_->engine->GetObject(request->id());
  if (!object.ok()) return ToGrpcStatus(object.status());
  ObjectToProto(*object, response, state_->engine->options().min_model_keypoints);
  return grpc::Status::OK;
}

grpc::Status ReacquisitionService::RenameObject(grpc::ServerContext* context,
                                                const v1::RenameObjectRequest* request,
                                                v1::ObjectInfo* response) {
  if (grpc::Status denied = state_->Authorize(*context, "RenameObject"); !denied.ok())
    return denied;
  Status status = CheckId(request->id(), "id");
  if (status.ok()) status = ValidateName(request->new_name(), "new_name");
  if (status.ok()) status = state_->engine->RenameObject(request->id(), request->new_name());
  if (!status.ok()) return ToGrpcStatus(status);
  StatusOr<Object> object = state_->engine->GetObject(request->id());
  if (object.ok()) ObjectToProto(*object, response, state_->engine->options().min_model_keypoints);
  spdlog::info("rename: object={} new_name=\"{}\" peer={} user={}", request->id(),
               ForLog(request->new_name()), context->peer(), UserForLog(*context));
  return grpc::Status::OK;
}

grpc::Status ReacquisitionService::DeleteObject(grpc::ServerContext* context,
                                                const v1::DeleteObjectRequest* request,
                                                v1::DeleteObjectResponse* response) {
  if (grpc::Status denied = state_->Authorize(*context, "DeleteObject"); !denied.ok())
    return denied;
  Status valid = CheckId(request->id(), "id");
  if (!valid.ok()) return ToGrpcStatus(valid);
  StatusOr<ObjectSummary> summary = state_->engine->GetSummary(request->id());
  if (!summary.ok()) return ToGrpcStatus(summary.status());
  Status removed = state_->engine->RemoveObject(request->id());
  if (!removed.ok()) return ToGrpcStatus(removed);
  SummaryToProto(*summary, response->mutable_object());
  spdlog::info("delete: object={} name=\"{}\" peer={} user={}", summary->id, summary->name,
               context->peer(), UserForLog(*context));
  return grpc::Status::OK;
}

grpc::Status ReacquisitionService::RegisterCamera(grpc::ServerContext* context,
                                                  const v1::RegisterCameraRequest* request,
                                                  v1::RegisterCameraResponse* /*response*/) {
  if (grpc::Status denied = state_->Authorize(*context, "RegisterCamera"); !denied.ok())
    return denied;
  auto run = [&]() -> Status {
    StatusOr<std::string> camera = CameraIdFromProto(request->camera_id(), "camera_id");
    if (!camera.ok()) return camera.status();
    if (!request->has_calibration()) return InvalidArgument("calibration is missing");
    StatusOr<CameraCalibration> calibration =
        CalibrationFromProto(request->calibration(), "calibration");
    if (!calibration.ok()) return calibration.status();
    REACQ_RETURN_IF_ERROR(state_->engine->RegisterCamera(*camera, *calibration));
    spdlog::info("camera registered: camera={} fx={} fy={} cx={} cy={} peer={}", *camera,
                 calibration->fx, calibration->fy, calibration->cx, calibration->cy,
                 context->peer());
    return Status::Ok();
  };
  return ToGrpcStatus(run());
}

grpc::Status ReacquisitionService::GetServerInfo(grpc::ServerContext* context,
                                                 const v1::GetServerInfoRequest* /*request*/,
                                                 v1::ServerInfo* response) {
  if (grpc::Status denied = state_->Authorize(*context, "GetServerInfo"); !denied.ok())
    return denied;
  response->set_version(ServerVersion());
  response->set_api("reacq.v1");
  const EngineOptions& engine_options = state_->engine->options();
  for (const OptionInfo& info : DescribeOptions()) {
    v1::EngineParameter* p = response->add_engine_parameters();
    p->set_name(info.name);
    StatusOr<std::string> value = GetOption(engine_options, info.name);
    p->set_value(value.ok() ? *value : "");
    p->set_default_value(info.default_value);
    p->set_description(info.description);
  }
  response->set_num_objects(state_->engine->num_objects());
  response->set_num_views(state_->engine->num_views());
  response->set_store(state_->options.store_description);
  const ServerLimits& l = state_->options.limits;
  v1::ServerLimits* limits = response->mutable_limits();
  limits->set_max_detect_streams(l.max_detect_streams);
  limits->set_max_watch_streams(l.max_watch_streams);
  limits->set_queue_depth(l.queue_depth);
  limits->set_max_image_width(l.max_image_width_px);
  limits->set_max_image_height(l.max_image_height_px);
  limits->set_max_message_bytes(l.max_message_bytes);
  limits->set_frame_cache_per_camera(l.frame_cache_per_camera);
  limits->set_workers(state_->pool.num_threads());
  limits->set_max_concurrent_teach(l.max_concurrent_teach);
  limits->set_max_queued_bytes(l.max_queued_bytes);
  limits->set_frame_cache_bytes(l.frame_cache_bytes);
  limits->set_max_working_side_px(engine_options.features.max_working_side_px);
  limits->set_max_frame_keypoints(engine_options.features.max_features);
  limits->set_max_view_keypoints(engine_options.features.max_view_keypoints);
  limits->set_memory_bound_bytes(WorstCaseRssBytes(l, engine_options, state_->pool.num_threads(),
                                                   state_->engine->num_keypoints()));
  const ServerStats s = stats();
  response->set_active_detect_streams(s.active_detect_streams);
  response->set_active_watch_streams(s.active_watch_streams);
  response->set_started_ns(state_->started_ns);
  response->set_frames_processed(s.frames_processed);
  response->set_frames_dropped(s.frames_dropped);
  return grpc::Status::OK;
}

}  // namespace reacq::server
