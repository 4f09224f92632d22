#include "server/convert.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "core/features/features.h"
#include "core/common/text.h"

namespace reacq::server {
namespace {

bool HasControlCharacter(const std::string& s) {
  for (unsigned char c : s) {
    if (c < 0x20 || c == 0x7f) return true;
  }
  return false;
}

std::string Num(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  std::ostringstream out;
  out << v;
  return out.str();
}

Status CheckFinite(double v, const std::string& field) {
  if (std::isfinite(v)) return Status::Ok();
  return InvalidArgument(field + " is " + Num(v) + "; it must be a finite number");
}

std::string SizeText(int64_t w, int64_t h) { return std::to_string(w) + "x" + std::to_string(h); }

Status CheckSizeLimit(int64_t width, int64_t height, const FrameLimits& limits,
                      const std::string& field) {
  if (width > limits.max_width_px || height > limits.max_height_px) {
    return InvalidArgument(field + " is " + SizeText(width, height) +
                           " px; this server accepts at most " +
                           SizeText(limits.max_width_px, limits.max_height_px));
  }
  return Status::Ok();
}

uint32_t BigEndian32(const unsigned char* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}

int ChannelsOf(v1::PixelFormat format) {
  switch (format) {
    case v1::PIXEL_FORMAT_GRAY8:
      return 1;
    case v1::PIXEL_FORMAT_BGR8:
    case v1::PIXEL_FORMAT_RGB8:
      return 3;
    case v1::PIXEL_FORMAT_BGRA8:
    case v1::PIXEL_FORMAT_RGBA8:
      return 4;
    default:
      return 0;
  }
}

StatusOr<cv::Mat> RawImageFromProto(const v1::RawImage& raw, const FrameLimits& limits,
                                    const std::string& field) {
  const int64_t width = raw.width();
  const int64_t height = raw.height();
  if (width == 0 || height == 0) {
    return InvalidArgument(field + " is empty (" + SizeText(width, height) + " px)");
  }
  REACQ_RETURN_IF_ERROR(CheckSizeLimit(width, height, limits, field));
  const int channels = ChannelsOf(raw.format());
  if (channels == 0) {
    return InvalidArgument(field + ".format is " + v1::PixelFormat_Name(raw.format()) +
                           "; use GRAY8, BGR8, RGB8, BGRA8 or RGBA8");
  }
  const int64_t packed = width * channels;
  const int64_t stride = raw.row_stride_bytes() == 0 ? packed : raw.row_stride_bytes();
  if (stride < packed) {
    return InvalidArgument(field + ".row_stride_bytes is " + std::to_string(stride) +
                           ", less than width * channels = " + std::to_string(packed));
  }
  const int64_t size = static_cast<int64_t>(raw.data().size());
  // The last row may or may not carry its padding.
  const int64_t minimum = stride * (height - 1) + packed;
  if (size != stride * height && size != minimum) {
    return InvalidArgument(field + ".data has " + std::to_string(size) + " bytes; a " +
                           SizeText(width, height) + " " + v1::PixelFormat_Name(raw.format()) +
                           " image with row stride " + std::to_string(stride) + " needs " +
                           std::to_string(stride * height));
  }
  const cv::Mat view(static_cast<int>(height), static_cast<int>(width), CV_8UC(channels),
                     const_cast<char*>(raw.data().data()), static_cast<size_t>(stride));
  cv::Mat out;
  switch (raw.format()) {
    case v1::PIXEL_FORMAT_GRAY8:
    case v1::PIXEL_FORMAT_BGR8:
      out = view.clone();
      break;
    case v1::PIXEL_FORMAT_RGB8:
      cv::cvtColor(view, out, cv::COLOR_RGB2BGR);
      break;
    case v1::PIXEL_FORMAT_BGRA8:
      cv::cvtColor(view, out, cv::COLOR_BGRA2BGR);
      break;
    case v1::PIXEL_FORMAT_RGBA8:
      cv::cvtColor(view, out, cv::COLOR_RGBA2BGR);
      break;
    default:
      break;  // rejected above
  }
  return out;
}

}  // namespace

Status ValidateName(const std::string& name, const std::string& field) {
  if (Trim(name).empty()) return InvalidArgument(field + " is missing (empty)");
  if (name.size() > kMaxNameBytes) {
    return InvalidArgument(field + " is " + std::to_string(name.size()) + " bytes long; at most " +
                           std::to_string(kMaxNameBytes) + " allowed");
  }
  if (HasControlCharacter(name)) {
    return InvalidArgument(field + " contains a control character");
  }
  return Status::Ok();
}

StatusOr<std::string> CameraIdFromProto(const std::string& camera_id, const std::string& field) {
  if (camera_id.empty()) return std::string(kDefaultCameraId);
  if (camera_id.size() > kMaxCameraIdBytes) {
    return InvalidArgument(field + " is " + std::to_string(camera_id.size()) +
                           " bytes long; at most " + std::to_string(kMaxCameraIdBytes) +
                           " allowed");
  }
  if (HasControlCharacter(camera_id)) {
    return InvalidArgument(field + " contains a control character");
  }
  return camera_id;
}

StatusOr<Polygon> PolygonFromProto(const v1::Polygon& polygon, const std::string& field) {
  const int n = polygon.points_size();
  if (n < 3) {
    return InvalidArgument(field + " has " + std::to_string(n) +
                           " point(s); a polygon needs at least 3");
  }
  if (n > kMaxPolygonVertices) {
    return InvalidArgument(field + " has " + std::to_string(n) + " points; at most " +
                           std::to_string(kMaxPolygonVertices) + " allowed");
  }
  Polygon out;
  out.reserve(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    const v1::Point2& p = polygon.points(i);
    const std::string at = field + ".points[" + std::to_string(i) + "]";
    REACQ_RETURN_IF_ERROR(CheckFinite(p.x(), at + ".x"));
    REACQ_RETURN_IF_ERROR(CheckFinite(p.y(), at + ".y"));
    out.emplace_back(p.x(), p.y());
  }
  return out;
}

StatusOr<Pose6D> PoseFromProto(const v1::Pose& pose, const std::string& field) {
  REACQ_RETURN_IF_ERROR(CheckFinite(pose.x_m(), field + ".x_m"));
  REACQ_RETURN_IF_ERROR(CheckFinite(pose.y_m(), field + ".y_m"));
  REACQ_RETURN_IF_ERROR(CheckFinite(pose.z_m(), field + ".z_m"));
  REACQ_RETURN_IF_ERROR(CheckFinite(pose.roll_rad(), field + ".roll_rad"));
  REACQ_RETURN_IF_ERROR(CheckFinite(pose.pitch_rad(), field + ".pitch_rad"));
  REACQ_RETURN_IF_ERROR(CheckFinite(pose.yaw_rad(), field + ".yaw_rad"));
  Pose6D out;
  out.x_m = pose.x_m();
  out.y_m = pose.y_m();
  out.z_m = pose.z_m();
  out.roll_rad = pose.roll_rad();
  out.pitch_rad = pose.pitch_rad();
  out.yaw_rad = pose.yaw_rad();
  return out;
}

StatusOr<CameraCalibration> CalibrationFromProto(const v1::CameraCalibration& calibration,
                                                 const std::string& field) {
  if (calibration.distortion_size() > 5) {
    return InvalidArgument(field + ".distortion has " +
                           std::to_string(calibration.distortion_size()) +
                           " values; at most 5 (k1, k2, p1, p2, k3)");
  }
  CameraCalibration out;
  out.fx = calibration.fx();
  out.fy = calibration.fy();
  out.cx = calibration.cx();
  out.cy = calibration.cy();
  for (int i = 0; i < calibration.distortion_size(); ++i) {
    out.distortion[static_cast<size_t>(i)] = calibration.distortion(i);
  }
  Status s = out.Check();
  if (!s.ok()) return InvalidArgument(field + ": " + s.message());
  return out;
}

namespace {

uint32_t Crc32(const unsigned char* p, size_t n) {
  static const auto* table = [] {
    auto* t = new uint32_t[256];
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xedb88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xffffffffu;
  for (size_t i = 0; i < n; ++i) c = table[(c ^ p[i]) & 0xff] ^ (c >> 8);
  return c ^ 0xffffffffu;
}

// PNG (ISO/IEC 15948 sec. 11.2.2): the IHDR chunk must come first, 13 bytes, with a valid CRC
// and a legal bit depth / colour type pair.
StatusOr<ImageHeader> ReadPngHeader(const unsigned char* b, size_t n) {
  if (n < 33) return InvalidArgument("PNG is truncated: " + std::to_string(n) + " bytes, no IHDR");
  if (BigEndian32(b + 8) != 13 || std::memcmp(b + 12, "IHDR", 4) != 0) {
    return InvalidArgument("PNG does not start with a 13-byte IHDR chunk");
  }
  if (Crc32(b + 12, 17) != BigEndian32(b + 29)) {
    return InvalidArgument("PNG IHDR has a wrong CRC (corrupt or edited header)");
  }
  const uint32_t w = BigEndian32(b + 16);
  const uint32_t h = BigEndian32(b + 20);
  if (w == 0 || h == 0 || w > 0x7fffffffu || h > 0x7fffffffu) {
    return InvalidArgument("PNG IHDR says " + SizeText(w, h) + " px, which PNG does not allow");
  }
  const int depth = b[24];
  const int colour = b[25];
  bool legal = false;
  switch (colour) {
    case 0:
      legal = depth == 1 || depth == 2 || depth == 4 || depth == 8 || depth == 16;
      break;
    case 3:
      legal = depth == 1 || depth == 2 || depth == 4 || depth == 8;
      break;
    case 2:
    case 4:
    case 6:
      legal = depth == 8 || depth == 16;
      break;
    default:
      break;
  }
  if (!legal || b[26] != 0 || b[27] != 0 || b[28] > 1) {
    return InvalidArgument("PNG IHDR is invalid (bit depth " + std::to_string(depth) +
                           ", colour type " + std::to_string(colour) + ")");
  }
  ImageHeader out;
  out.format = ImageHeader::Format::kPng;
  out.width = static_cast<int64_t>(w);
  out.height = static_cast<int64_t>(h);
  return out;
}

// JPEG (ITU T.81 annex B): walks the marker segments up to the frame header (SOFn), each
// segment's length checked against the bytes present; then counts the scans, skipping their
// entropy-coded data, so that a progressive file with thousands of scans (a CPU bomb: each scan
// is a pass over the whole coefficient buffer) is refused before decoding.
StatusOr<ImageHeader> ReadJpegHeader(const unsigned char* b, size_t n) {
  ImageHeader out;
  out.format = ImageHeader::Format::kJpeg;
  bool have_frame = false;
  bool ended = false;
  size_t i = 2;
  for (;;) {
    if (i >= n) break;
    if (b[i] != 0xff) {
      return InvalidArgument("JPEG is malformed: no marker at byte " + std::to_string(i));
    }
    while (i < n && b[i] == 0xff) ++i;  // fill bytes
    if (i >= n) break;
    const unsigned char marker = b[i++];
    if (marker == 0x00 || marker == 0xd8) {
      return InvalidArgument("JPEG is malformed: unexpected marker at byte " +
                             std::to_string(i - 2));
    }
    if (marker == 0xd9) {  // EOI
      ended = true;
      break;
    }
    if (marker == 0x01 || (marker >= 0xd0 && marker <= 0xd7)) {  // no length
      continue;
    }
    if (i + 2 > n) break;
    const size_t length = (size_t{b[i]} << 8) | b[i + 1];
    if (length < 2 || i + length > n) break;  // truncated segment
    const unsigned char* seg = b + i + 2;     // the segment's payload, length - 2 bytes
    const bool is_sof =
        marker >= 0xc0 && marker <= 0xcf && marker != 0xc4 && marker != 0xc8 && marker != 0xcc;
    if (is_sof) {
      if (have_frame) return InvalidArgument("JPEG has a second frame header (SOF)");
      // Baseline, extended and progressive, Huffman or arithmetic: what libjpeg decodes.
      if (marker != 0xc0 && marker != 0xc1 && marker != 0xc2 && marker != 0xc9 && marker != 0xca) {
        return InvalidArgument("JPEG process SOF" + std::to_string(marker - 0xc0) +
                               " (lossless or hierarchical) is not supported");
      }
      if (length < 8) return InvalidArgument("JPEG frame header is truncated");
      const int precision = seg[0];
      out.height = (int64_t{seg[1]} << 8) | seg[2];
      out.width = (int64_t{seg[3]} << 8) | seg[4];
      const int components = seg[5];
      if (precision != 8) {
        return InvalidArgument("JPEG sample precision is " + std::to_string(precision) +
                               " bits; only 8 is supported");
      }
      if (components != 1 && components != 3 && components != 4) {
        return InvalidArgument("JPEG has " + std::to_string(components) +
                               " components; 1, 3 or 4 are supported");
      }
      if (length != 8 + 3 * static_cast<size_t>(components)) {
        return InvalidArgument("JPEG frame header length does not match its components");
      }
      if (out.width == 0 || out.height == 0) {
        return InvalidArgument("JPEG frame header says " + SizeText(out.width, out.height) +
                               " px (a height defined later, DNL, is not supported)");
      }
      have_frame = true;
    }
    i += length;
    if (marker == 0xda) {  // SOS: entropy-coded data follows up to the next real marker
      if (!have_frame) return InvalidArgument("JPEG has a scan before its frame header");
      if (++out.num_scans > kMaxJpegScans) {
        return InvalidArgument("JPEG has more than " + std::to_string(kMaxJpegScans) + " scans");
      }
      // 0xff 0x00 is a stuffed byte, 0xff 0xd0..0xd7 a restart marker, 0xff 0xff fill; any
      // other 0xff xx is the next marker.
      while (i + 1 < n) {
        if (b[i] == 0xff) {
          const unsigned char next = b[i + 1];
          if (next == 0x00 || (next >= 0xd0 && next <= 0xd7)) {
            i += 2;
            continue;
          }
          if (next != 0xff) break;
        }
        ++i;
      }
      if (i + 1 >= n) {
        return InvalidArgument("JPEG is truncated: scan " + std::to_string(out.num_scans) +
                               " has no end (no EOI marker)");
      }
    }
  }
  if (!have_frame) {
    return InvalidArgument("JPEG is truncated or malformed: no frame header (SOF) found in " +
                           std::to_string(n) + " bytes");
  }
  if (out.num_scans == 0) return InvalidArgument("JPEG is truncated: no scan data");
  if (!ended) return InvalidArgument("JPEG is truncated: no end of image (EOI) marker");
  return out;
}

}  // namespace

StatusOr<ImageHeader> ReadImageHeader(const std::string& bytes) {
  const auto* b = reinterpret_cast<const unsigned char*>(bytes.data());
  const size_t n = bytes.size();
  static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (n >= 8 && std::memcmp(b, kPng, 8) == 0) return ReadPngHeader(b, n);
  if (n >= 3 && b[0] == 0xff && b[1] == 0xd8 && b[2] == 0xff) return ReadJpegHeader(b, n);
  std::string start;
  for (size_t i = 0; i < std::min<size_t>(n, 4); ++i) {
    static const char kHex[] = "0123456789abcdef";
    start += kHex[b[i] >> 4];
    start += kHex[b[i] & 15];
  }
  return InvalidArgument("image is not JPEG or PNG (" + std::to_string(n) +
                         " bytes starting with 0x" + start + "); only JPEG and PNG are accepted");
}

std::optional<ImageSize> ProbeEncodedImageSize(const std::string& bytes) {
  StatusOr<ImageHeader> header = ReadImageHeader(bytes);
  if (!header.ok()) return std::nullopt;
  const auto clamp = [](int64_t v) { return static_cast<int>(std::min<int64_t>(v, 0x7fffffff)); };
  return ImageSize{clamp(header->width), clamp(header->height)};
}

StatusOr<cv::Mat> DecodeEncodedImage(const std::string& bytes, const FrameLimits& limits,
                                     const std::string& field) {
  StatusOr<ImageHeader> header = ReadImageHeader(bytes);
  if (!header.ok()) return InvalidArgument(field + ": " + header.status().message());
  REACQ_RETURN_IF_ERROR(CheckSizeLimit(header->width, header->height, limits, field));
  StatusOr<cv::Mat> decoded = DecodeImage(bytes);
  if (!decoded.ok()) return InvalidArgument(field + ": " + decoded.status().message());
  if (decoded->cols != header->width || decoded->rows != header->height) {
    return InvalidArgument(field + " decoded to " + SizeText(decoded->cols, decoded->rows) +
                           " px but its header says " + SizeText(header->width, header->height));
  }
  return decoded;
}

StatusOr<cv::Mat> ImageFromProto(const v1::Image& image, const FrameLimits& limits,
                                 const std::string& field) {
  switch (image.data_case()) {
    case v1::Image::kRaw:
      return RawImageFromProto(image.raw(), limits, field + ".raw");
    case v1::Image::kEncoded:
      if (image.encoded().empty()) return InvalidArgument(field + ".encoded is empty (0 bytes)");
      return DecodeEncodedImage(image.encoded(), limits, field);
    case v1::Image::DATA_NOT_SET:
      break;
  }
  return InvalidArgument(field + " is missing: send encoded JPEG/PNG bytes or raw pixels");
}

StatusOr<Frame> FrameFromProto(const v1::Frame& frame, const FrameLimits& limits,
                               int64_t receive_time_ns, const std::string& field) {
  Frame out;
  StatusOr<std::string> camera = CameraIdFromProto(frame.camera_id(), field + ".camera_id");
  if (!camera.ok()) return camera.status();
  out.camera_id = std::move(*camera);
  if (frame.timestamp_ns() < 0) {
    return InvalidArgument(field + ".timestamp_ns is " + std::to_string(frame.timestamp_ns()) +
                           "; it must be >= 0 (0 = unknown)");
  }
  out.timestamp_ns = frame.timestamp_ns() != 0 ? frame.timestamp_ns() : receive_time_ns;
  if (frame.has_robot_pose()) {
    StatusOr<Pose6D> pose = PoseFromProto(frame.robot_pose(), field + ".robot_pose");
    if (!pose.ok()) return pose.status();
    out.robot_pose = *pose;
  }
  if (frame.has_calibration()) {
    StatusOr<CameraCalibration> calibration =
        CalibrationFromProto(frame.calibration(), field + ".calibration");
    if (!calibration.ok()) return calibration.status();
    out.calibration = *calibration;
  }
  StatusOr<cv::Mat> image = ImageFromProto(frame.image(), limits, field + ".image");
  if (!image.ok()) return image.status();
  out.image = std::move(*image);
  return out;
}

Status ValidateGestureOnFrame(const Polygon& gesture, const Frame& frame,
                              const std::string& field) {
  Status s = ValidateGesture(gesture, frame.image.cols, frame.image.rows);
  if (!s.ok()) return InvalidArgument(field + ": " + s.message());
  return Status::Ok();
}

void PolygonToProto(const Polygon& polygon, v1::Polygon* out) {
  out->clear_points();
  for (const cv::Point2d& p : polygon) {
    v1::Point2* q = out->add_points();
    q->set_x(p.x);
    q->set_y(p.y);
  }
}

void HomographyToProto(const Homography& h, v1::Homography* out) {
  out->clear_m();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out->add_m(h(r, c));
  }
}

void PoseToProto(const Pose6D& pose, v1::Pose* out) {
  out->set_x_m(pose.x_m);
  out->set_y_m(pose.y_m);
  out->set_z_m(pose.z_m);
  out->set_roll_rad(pose.roll_rad);
  out->set_pitch_rad(pose.pitch_rad);
  out->set_yaw_rad(pose.yaw_rad);
}

void CalibrationToProto(const CameraCalibration& calibration, v1::CameraCalibration* out) {
  out->set_fx(calibration.fx);
  out->set_fy(calibration.fy);
  out->set_cx(calibration.cx);
  out->set_cy(calibration.cy);
  out->clear_distortion();
  for (double d : calibration.distortion) out->add_distortion(d);
}

void DetectionToProto(const Detection& detection, v1::Detection* out) {
  out->set_object_id(detection.object_id);
  out->set_name(detection.name);
  out->set_confidence(detection.confidence);
  PolygonToProto(detection.polygon, out->mutable_polygon());
  HomographyToProto(detection.frame_from_view, out->mutable_frame_from_view());
  HomographyToProto(detection.frame_from_teach, out->mutable_frame_from_teach());
  out->set_view_id(detection.view_id);
  out->set_num_inliers(detection.num_inliers);
  out->set_num_matches(detection.num_matches);
  out->set_source(detection.source == DetectionSource::kTracked ? v1::TRACKED : v1::REACQUIRED);
  out->set_bridged(detection.bridged);
}

void ViewAddedToProto(const ViewAdded& added, const std::string& name, v1::ViewAdded* out) {
  out->set_object_id(added.object_id);
  out->set_name(name);
  out->set_view_id(added.view_id);
  out->set_replaced_view_id(added.replaced_view_id);
  out->set_scale_to_teach(added.scale_to_teach);
  out->set_reason(added.reason);
}

void ViewToProto(const View& view, v1::ViewInfo* out) {
  out->set_id(view.id);
  out->set_timestamp_ns(view.timestamp_ns);
  out->set_camera_id(view.camera_id);
  out->set_from_user(view.from_user);
  out->set_num_keypoints(view.num_keypoints());
  out->set_scale_to_teach(view.scale_to_teach);
  PolygonToProto(view.gesture, out->mutable_gesture());
  if (view.robot_pose) PoseToProto(*view.robot_pose, out->mutable_robot_pose());
  out->set_image_width(view.image_width);
  out->set_image_height(view.image_height);
}

namespace {

void LastSeenToProto(const LastSeen& seen, v1::LastSeen* out) {
  out->set_timestamp_ns(seen.timestamp_ns);
  out->set_camera_id(seen.camera_id);
  PolygonToProto(seen.polygon, out->mutable_polygon());
  out->set_confidence(seen.confidence);
  out->set_view_id(seen.view_id);
  if (seen.robot_pose) PoseToProto(*seen.robot_pose, out->mutable_robot_pose());
}

void WorldToProto(const WorldEstimate& world, v1::WorldEstimate* out) {
  out->set_x_m(world.x_m);
  out->set_y_m(world.y_m);
  out->set_z_m(world.z_m);
  out->set_heading_rad(world.heading_rad);
}

}  // namespace

void SummaryToProto(const ObjectSummary& summary, v1::ObjectInfo* out) {
  out->Clear();
  out->set_id(summary.id);
  out->set_name(summary.name);
  out->set_num_views(summary.num_views);
  out->set_num_keypoints(summary.num_keypoints);
  out->set_created_ns(summary.created_ns);
  out->set_trackable_only(summary.trackable_only);
  if (summary.last_seen) LastSeenToProto(*summary.last_seen, out->mutable_last_seen());
  if (summary.world) WorldToProto(*summary.world, out->mutable_world());
}

void ObjectToProto(const Object& object, v1::ObjectInfo* out, int min_model_keypoints) {
  out->Clear();
  out->set_trackable_only(std::none_of(object.views.begin(), object.views.end(),
                                       [&](const View& v) {
                                         return v.num_keypoints() >= min_model_keypoints;
                                       }));
  out->set_id(object.id);
  out->set_name(object.name);
  out->set_num_views(static_cast<int>(object.views.size()));
  out->set_num_keypoints(object.views.empty() ? 0 : object.views[0].num_keypoints());
  out->set_created_ns(object.created_ns);
  if (object.last_seen) LastSeenToProto(*object.last_seen, out->mutable_last_seen());
  if (object.world) WorldToProto(*object.world, out->mutable_world());
  for (const View& v : object.views) ViewToProto(v, out->add_views());
}

}  // namespace reacq::server
