// The one place where wire messages (reacq.v1) become core types and back, with the validation
// of requests: every check that can name the offending field does so here ("frame.robot_pose.x_m
// is NaN"), before the engine sees the request. Errors are reacq::Status (INVALID_ARGUMENT),
// mapped to gRPC by status_mapping.h like the engine's own.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "core/camera/camera.h"
#include "core/common/status.h"
#include "core/engine/reacquirer.h"
#include "core/geometry/polygon.h"
#include "core/model/model.h"
#include "reacq/v1/reacq.pb.h"

namespace reacq::server {

inline constexpr const char* kDefaultCameraId = "default";
inline constexpr size_t kMaxNameBytes = 256;
inline constexpr size_t kMaxCameraIdBytes = 128;
inline constexpr int kMaxPolygonVertices = 1024;

struct FrameLimits {
  int max_width_px = 4096;
  int max_height_px = 4096;
};

// ---- validation of fields ----

// Non-empty once trimmed, at most kMaxNameBytes, no control characters. `field` names it.
Status ValidateName(const std::string& name, const std::string& field);
// "" becomes "default"; at most kMaxCameraIdBytes, no control characters.
StatusOr<std::string> CameraIdFromProto(const std::string& camera_id, const std::string& field);

// At least 3 and at most kMaxPolygonVertices vertices, all finite.
StatusOr<Polygon> PolygonFromProto(const v1::Polygon& polygon, const std::string& field);
// Every component finite.
StatusOr<Pose6D> PoseFromProto(const v1::Pose& pose, const std::string& field);
// At most 5 distortion values (missing ones are 0); passes CameraCalibration::Check().
StatusOr<CameraCalibration> CalibrationFromProto(const v1::CameraCalibration& calibration,
                                                 const std::string& field);

// The header of an encoded image, read without decoding, so that an image that is not JPEG or
// PNG, malformed, or oversized is refused before any decoder runs (a 5 MB TIFF or a 10 KB WebP
// can decompress to gigabytes). PNG: the IHDR chunk (first, 13 bytes, CRC checked). JPEG: the
// marker segments walked to the frame header (SOF0/1/2/9/10, 8-bit, 1/3/4 components), then the
// scans counted. INVALID_ARGUMENT naming what is wrong otherwise.
inline constexpr int kMaxJpegScans = 100;
struct ImageHeader {
  enum class Format { kPng, kJpeg };
  Format format = Format::kPng;
  int64_t width = 0;
  int64_t height = 0;
  int num_scans = 0;  // JPEG only
};
StatusOr<ImageHeader> ReadImageHeader(const std::string& bytes);

// Width and height from ReadImageHeader; nullopt when it refuses the bytes.
struct ImageSize {
  int width = 0;
  int height = 0;
};
std::optional<ImageSize> ProbeEncodedImageSize(const std::string& bytes);

// JPEG or PNG bytes -> 8-bit BGR: the header read and checked against `limits` first, then
// decoded, then the decoded size checked against the header's. `field` names the bytes.
StatusOr<cv::Mat> DecodeEncodedImage(const std::string& bytes, const FrameLimits& limits,
                                     const std::string& field);

// Encoded (JPEG/PNG, DecodeEncodedImage) or raw pixels -> an 8-bit BGR or grey image within
// `limits`. INVALID_ARGUMENT for a missing/empty/undecodable image, an inconsistent raw buffer,
// an unspecified pixel format, or a size over the limits.
StatusOr<cv::Mat> ImageFromProto(const v1::Image& image, const FrameLimits& limits,
                                 const std::string& field);

// A whole frame. `receive_time_ns` stands in for a missing (0) timestamp.
StatusOr<Frame> FrameFromProto(const v1::Frame& frame, const FrameLimits& limits,
                               int64_t receive_time_ns, const std::string& field = "frame");

// The gesture against the frame it was drawn on (ValidateGesture, with the field named).
Status ValidateGestureOnFrame(const Polygon& gesture, const Frame& frame,
                              const std::string& field = "gesture");

// ---- core -> wire ----

void PolygonToProto(const Polygon& polygon, v1::Polygon* out);
void HomographyToProto(const Homography& h, v1::Homography* out);
void PoseToProto(const Pose6D& pose, v1::Pose* out);
void CalibrationToProto(const CameraCalibration& calibration, v1::CameraCalibration* out);
void DetectionToProto(const Detection& detection, v1::Detection* out);
void ViewAddedToProto(const ViewAdded& added, const std::string& name, v1::ViewAdded* out);
void ViewToProto(const View& view, v1::ViewInfo* out);
// An object without its views (lists).
void SummaryToProto(const ObjectSummary& summary, v1::ObjectInfo* out);
// An object with a ViewInfo per view.
// `min_model_keypoints` (the engine's option) decides trackable_only: no view holds as many.
void ObjectToProto(const Object& object, v1::ObjectInfo* out, int min_model_keypoints);

}  // namespace reacq::server
