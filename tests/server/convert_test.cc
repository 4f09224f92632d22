#include "server/convert.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "tests/server/test_util.h"

namespace reacq::server {
namespace {

using ::testing::HasSubstr;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

v1::Polygon MakePolygon(const std::vector<std::pair<double, double>>& points) {
  v1::Polygon p;
  for (const auto& [x, y] : points) {
    v1::Point2* q = p.add_points();
    q->set_x(x);
    q->set_y(y);
  }
  return p;
}

void ExpectInvalid(const Status& status, const std::string& fragment) {
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument) << status.ToString();
  EXPECT_THAT(status.message(), HasSubstr(fragment));
}

TEST(ValidateName, RefusesMissingLongAndControlCharacters) {
  EXPECT_TRUE(ValidateName("tire pallet", "name").ok());
  ExpectInvalid(ValidateName("", "name"), "name is missing");
  ExpectInvalid(ValidateName("  \t", "new_name"), "new_name is missing");
  ExpectInvalid(ValidateName(std::string(300, 'a'), "name"), "300 bytes");
  ExpectInvalid(ValidateName("a\nb", "name"), "control character");
}

TEST(CameraIdFromProto, DefaultsAndLimits) {
  EXPECT_EQ(*CameraIdFromProto("", "camera_id"), "default");
  EXPECT_EQ(*CameraIdFromProto("front", "camera_id"), "front");
  ExpectInvalid(CameraIdFromProto(std::string(200, 'c'), "frame.camera_id").status(),
                "frame.camera_id is 200 bytes");
}

TEST(PolygonFromProto, NeedsThreeFinitePoints) {
  auto ok = PolygonFromProto(MakePolygon({{1, 2}, {3, 4}, {5, 7}}), "gesture");
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->size(), 3u);
  EXPECT_EQ((*ok)[2], cv::Point2d(5, 7));
  ExpectInvalid(PolygonFromProto(MakePolygon({{1, 2}, {3, 4}}), "gesture").status(),
                "gesture has 2 point(s); a polygon needs at least 3");
  ExpectInvalid(PolygonFromProto(MakePolygon({}), "gesture").status(), "has 0 point(s)");
  ExpectInvalid(PolygonFromProto(MakePolygon({{1, 2}, {kNaN, 4}, {5, 6}}), "gesture").status(),
                "gesture.points[1].x is NaN");
  ExpectInvalid(PolygonFromProto(MakePolygon({{1, 2}, {3, 4}, {5, -kInf}}), "gesture").status(),
                "gesture.points[2].y is -inf");
  std::vector<std::pair<double, double>> many(2000, {1.0, 1.0});
  ExpectInvalid(PolygonFromProto(MakePolygon(many), "gesture").status(), "at most 1024");
}

TEST(PoseFromProto, EveryComponentMustBeFinite) {
  v1::Pose pose;
  pose.set_x_m(1);
  pose.set_yaw_rad(0.5);
  auto ok = PoseFromProto(pose, "frame.robot_pose");
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->x_m, 1);
  EXPECT_EQ(ok->yaw_rad, 0.5);
  const std::vector<std::pair<std::string, void (v1::Pose::*)(double)>> fields = {
      {"x_m", &v1::Pose::set_x_m},
      {"y_m", &v1::Pose::set_y_m},
      {"z_m", &v1::Pose::set_z_m},
      {"roll_rad", &v1::Pose::set_roll_rad},
      {"pitch_rad", &v1::Pose::set_pitch_rad},
      {"yaw_rad", &v1::Pose::set_yaw_rad}};
  for (const auto& [name, setter] : fields) {
    v1::Pose bad;
    (bad.*setter)(kNaN);
    ExpectInvalid(PoseFromProto(bad, "frame.robot_pose").status(),
                  "frame.robot_pose." + name + " is NaN");
  }
}

TEST(CalibrationFromProto, ChecksValuesAndCount) {
  v1::CameraCalibration c;
  c.set_fx(500);
  c.set_fy(510);
  c.set_cx(320);
  c.set_cy(240);
  c.add_distortion(-0.1);
  c.add_distortion(0.01);
  auto ok = CalibrationFromProto(c, "calibration");
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ(ok->fy, 510);
  EXPECT_EQ(ok->distortion[0], -0.1);
  EXPECT_EQ(ok->distortion[4], 0.0);
  v1::CameraCalibration too_many = c;
  for (int i = 0; i < 4; ++i) too_many.add_distortion(0);
  ExpectInvalid(CalibrationFromProto(too_many, "calibration").status(), "6 values; at most 5");
  v1::CameraCalibration negative = c;
  negative.set_fx(-1);
  ExpectInvalid(CalibrationFromProto(negative, "frame.calibration").status(),
                "frame.calibration: camera calibration fx=");
  v1::CameraCalibration nan = c;
  nan.set_cy(kNaN);
  ExpectInvalid(CalibrationFromProto(nan, "calibration").status(), "non-finite");
  EXPECT_TRUE(CalibrationFromProto(v1::CameraCalibration(), "calibration").ok());  // ideal
}

TEST(ProbeEncodedImageSize, ReadsPngAndJpegHeaders) {
  cv::Mat image(37, 53, CV_8UC3, cv::Scalar(10, 20, 30));
  auto png = ProbeEncodedImageSize(testing::EncodePng(image));
  ASSERT_TRUE(png.has_value());
  EXPECT_EQ(png->width, 53);
  EXPECT_EQ(png->height, 37);
  auto jpeg = ProbeEncodedImageSize(testing::EncodeJpeg(image));
  ASSERT_TRUE(jpeg.has_value());
  EXPECT_EQ(jpeg->width, 53);
  EXPECT_EQ(jpeg->height, 37);
  auto real = ProbeEncodedImageSize(testing::ReadFileBytes(testing::SamplePath("box.png")));
  ASSERT_TRUE(real.has_value());
  EXPECT_EQ(real->width, 324);
  EXPECT_EQ(real->height, 223);
  EXPECT_FALSE(ProbeEncodedImageSize("not an image").has_value());
  EXPECT_FALSE(ProbeEncodedImageSize(testing::EncodeJpeg(image).substr(0, 6)).has_value());
}

// A PNG header claiming 60000 x 50000 px followed by nothing: refused before decoding.
std::string HugePngHeader() {
  std::string bytes = "\x89PNG\r\n\x1a\n";
  bytes += std::string("\x00\x00\x00\x0dIHDR", 8);
  const uint32_t w = 60000, h = 50000;
  for (uint32_t v : {w, h}) {
    for (int shift = 24; shift >= 0; shift -= 8)
      bytes.push_back(static_cast<char>((v >> shift) & 0xff));
  }
  bytes += std::string("\x08\x02\x00\x00\x00", 5);
  // The IHDR CRC (over type and data), which the header reader checks.
  uint32_t c = 0xffffffffu;
  for (size_t i = 12; i < bytes.size(); ++i) {
    c ^= static_cast<unsigned char>(bytes[i]);
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xedb88320u ^ (c >> 1) : c >> 1;
  }
  c ^= 0xffffffffu;
  for (int shift = 24; shift >= 0; shift -= 8)
    bytes.push_back(static_cast<char>((c >> shift) & 0xff));
  return bytes;
}

TEST(ImageFromProto, DecodesEncodedImages) {
  FrameLimits limits;
  v1::Image image;
  image.set_encoded(testing::ReadFileBytes(testing::SamplePath("box_in_scene.png")));
  auto decoded = ImageFromProto(image, limits, "frame.image");
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  EXPECT_EQ(decoded->cols, 512);
  EXPECT_EQ(decoded->rows, 384);
}

TEST(ImageFromProto, RefusesMissingEmptyUndecodableAndOversizedImages) {
  FrameLimits limits;
  ExpectInvalid(ImageFromProto(v1::Image(), limits, "frame.image").status(),
                "frame.image is missing");
  v1::Image empty;
  empty.set_encoded("");
  ExpectInvalid(ImageFromProto(empty, limits, "frame.image").status(),
                "frame.image.encoded is empty");
  v1::Image garbage;
  garbage.set_encoded(std::string(1000, 'x'));
  ExpectInvalid(ImageFromProto(garbage, limits, "frame.image").status(),
                "frame.image: image is not JPEG or PNG (1000 bytes starting with 0x78787878)");
  v1::Image huge;
  huge.set_encoded(HugePngHeader());
  ExpectInvalid(ImageFromProto(huge, limits, "frame.image").status(),
                "frame.image is 60000x50000 px; this server accepts at most 4096x4096");
  // Over a smaller configured limit, from the header.
  FrameLimits small{100, 100};
  v1::Image wide;
  wide.set_encoded(testing::EncodeJpeg(cv::Mat(50, 150, CV_8UC3, cv::Scalar::all(0))));
  ExpectInvalid(ImageFromProto(wide, small, "frame.image").status(), "150x50 px");
}

// Issue 12: formats other than the proto's JPEG and PNG reached OpenCV's decoders.
TEST(ImageFromProto, OnlyJpegAndPngReachADecoder) {
  const cv::Mat image(20, 30, CV_8UC3, cv::Scalar(1, 2, 3));
  for (const char* ext : {".bmp", ".tiff", ".webp", ".ppm", ".exr", ".jp2", ".hdr", ".ras"}) {
    std::vector<uchar> bytes;
    try {
      if (!cv::imencode(ext,
                        ext == std::string(".exr") || ext == std::string(".hdr")
                            ? cv::Mat(20, 30, CV_32FC3, cv::Scalar::all(0.5))
                            : image,
                        bytes)) {
        continue;
      }
    } catch (const cv::Exception&) {
      continue;  // encoder not built into this OpenCV
    }
    v1::Image encoded;
    encoded.set_encoded(std::string(bytes.begin(), bytes.end()));
    ExpectInvalid(ImageFromProto(encoded, FrameLimits(), "frame.image").status(),
                  "only JPEG and PNG are accepted");
  }
}

TEST(ReadImageHeader, AcceptsBaselineAndProgressiveJpegAndEveryPngColourType) {
  const cv::Mat colour(21, 34, CV_8UC3, cv::Scalar(10, 200, 30));
  std::vector<uchar> progressive;
  cv::imencode(".jpg", colour, progressive, {cv::IMWRITE_JPEG_PROGRESSIVE, 1});
  for (const std::string& bytes :
       {testing::EncodeJpeg(colour), std::string(progressive.begin(), progressive.end()),
        testing::EncodeJpeg(cv::Mat(21, 34, CV_8UC1, cv::Scalar(7))), testing::EncodePng(colour),
        testing::EncodePng(cv::Mat(21, 34, CV_8UC1, cv::Scalar(7))),
        testing::EncodePng(cv::Mat(21, 34, CV_16UC1, cv::Scalar(7))),
        testing::EncodePng(cv::Mat(21, 34, CV_8UC4, cv::Scalar(7, 8, 9, 10)))}) {
    StatusOr<ImageHeader> header = ReadImageHeader(bytes);
    ASSERT_TRUE(header.ok()) << header.status().ToString();
    EXPECT_EQ(header->width, 34);
    EXPECT_EQ(header->height, 21);
    StatusOr<cv::Mat> decoded = DecodeEncodedImage(bytes, FrameLimits(), "image");
    ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
    EXPECT_EQ(decoded->size(), cv::Size(34, 21));
  }
  StatusOr<ImageHeader> p = ReadImageHeader(std::string(progressive.begin(), progressive.end()));
  ASSERT_TRUE(p.ok());
  EXPECT_GT(p->num_scans, 1);  // a progressive JPEG has several scans, all walked
}

std::string ReplaceFirstSof0(std::string jpeg, unsigned char marker) {
  for (size_t i = 2; i + 3 < jpeg.size();) {
    if (static_cast<unsigned char>(jpeg[i + 1]) == 0xc0) {
      jpeg[i + 1] = static_cast<char>(marker);
      return jpeg;
    }
    i += 2 +
         ((static_cast<unsigned char>(jpeg[i + 2]) << 8) | static_cast<unsigned char>(jpeg[i + 3]));
  }
  return jpeg;
}

TEST(ReadImageHeader, RefusesMalformedTruncatedAndUnsupportedHeaders) {
  const std::string jpeg = testing::EncodeJpeg(cv::Mat(16, 16, CV_8UC3, cv::Scalar(9, 9, 9)));
  const std::string png = testing::EncodePng(cv::Mat(16, 16, CV_8UC3, cv::Scalar(9, 9, 9)));
  auto refused = [](const std::string& bytes, const std::string& fragment) {
    StatusOr<ImageHeader> h = ReadImageHeader(bytes);
    EXPECT_FALSE(h.ok());
    if (!h.ok()) ExpectInvalid(h.status(), fragment);
  };
  refused("", "not JPEG or PNG (0 bytes");
  refused(std::string("\xff\xd8", 2), "not JPEG or PNG");
  refused(jpeg.substr(0, 3), "no frame header");
  refused(jpeg.substr(0, 30), "no frame header");
  refused(ReplaceFirstSof0(jpeg, 0xc3), "SOF3 (lossless or hierarchical) is not supported");
  refused(testing::JpegWithFrameSize(16, 0), "DNL");
  // A scan before any frame header, and a second frame header.
  refused(std::string("\xff\xd8\xff\xda\x00\x02\x00\xff\xd9", 9), "scan before its frame");
  {
    size_t sof = jpeg.find(std::string("\xff\xc0", 2));
    ASSERT_NE(sof, std::string::npos);
    const size_t length = (static_cast<unsigned char>(jpeg[sof + 2]) << 8) |
                          static_cast<unsigned char>(jpeg[sof + 3]);
    std::string twice = jpeg;
    twice.insert(sof, jpeg.substr(sof, 2 + length));
    refused(twice, "second frame header");
  }
  // A progressive CPU bomb: more scans than kMaxJpegScans.
  {
    std::string many = jpeg.substr(0, jpeg.size() - 2);  // without EOI
    const size_t sos = many.find(std::string("\xff\xda", 2));
    ASSERT_NE(sos, std::string::npos);
    const std::string scan = many.substr(sos);
    for (int i = 0; i < kMaxJpegScans; ++i) many += scan;
    many += "\xff\xd9";
    refused(many, "more than 100 scans");
  }
  refused(png.substr(0, 20), "PNG is truncated");
  refused(testing::PngWithHeaderSize(0, 16), "0x16 px, which PNG does not allow");
  refused(testing::PngWithHeaderSize(16, 16, false).replace(24, 1, "\x03"), "wrong CRC");
  {
    std::string bad_depth = png;
    bad_depth[24] = 3;  // 3-bit RGB does not exist
    uint32_t c = 0xffffffffu;
    for (size_t i = 12; i < 29; ++i) {
      c ^= static_cast<unsigned char>(bad_depth[i]);
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xedb88320u ^ (c >> 1) : c >> 1;
    }
    c ^= 0xffffffffu;
    for (int k = 0; k < 4; ++k) bad_depth[29 + k] = static_cast<char>(c >> (24 - 8 * k));
    refused(bad_depth, "bit depth 3, colour type 2");
  }
}

TEST(DecodeEncodedImage, ALyingHeaderIsRefused) {
  // IHDR says 4000x4000 over the data of a 16x16 image: libpng runs out of data.
  ExpectInvalid(
      DecodeEncodedImage(testing::PngWithHeaderSize(4000, 4000), FrameLimits(), "image").status(),
      "image");
  // A JPEG cut inside its scan (no EOI) is refused before decoding.
  const std::string jpeg = testing::EncodeJpeg(cv::Mat(64, 64, CV_8UC3, cv::Scalar(1, 50, 99)));
  ExpectInvalid(
      DecodeEncodedImage(jpeg.substr(0, jpeg.size() - 40), FrameLimits(), "image").status(),
      "image: JPEG is truncated");
}

TEST(ImageFromProto, ConvertsRawFormatsToBgr) {
  FrameLimits limits;
  // 2 x 1 RGB: red, green.
  v1::Image image;
  v1::RawImage* raw = image.mutable_raw();
  raw->set_width(2);
  raw->set_height(1);
  raw->set_format(v1::PIXEL_FORMAT_RGB8);
  raw->set_data(std::string("\xff\x00\x00\x00\xff\x00", 6));
  auto rgb = ImageFromProto(image, limits, "frame.image");
  ASSERT_TRUE(rgb.ok()) << rgb.status().ToString();
  ASSERT_EQ(rgb->type(), CV_8UC3);
  EXPECT_EQ(rgb->at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 255));  // BGR red
  EXPECT_EQ(rgb->at<cv::Vec3b>(0, 1), cv::Vec3b(0, 255, 0));

  // RGBA with a padded stride of 12 bytes per row, 2 rows.
  raw->set_format(v1::PIXEL_FORMAT_RGBA8);
  raw->set_height(2);
  raw->set_row_stride_bytes(12);
  std::string data(24, '\0');
  data[0] = '\x10';           // pixel (0,0) R
  data[12 + 4 + 2] = '\x20';  // pixel (1,1) B
  raw->set_data(data);
  auto rgba = ImageFromProto(image, limits, "frame.image");
  ASSERT_TRUE(rgba.ok()) << rgba.status().ToString();
  EXPECT_EQ(rgba->at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 0x10));
  EXPECT_EQ(rgba->at<cv::Vec3b>(1, 1), cv::Vec3b(0x20, 0, 0));

  raw->set_format(v1::PIXEL_FORMAT_GRAY8);
  raw->set_row_stride_bytes(0);
  raw->set_data(std::string(4, '\x7f'));
  auto gray = ImageFromProto(image, limits, "frame.image");
  ASSERT_TRUE(gray.ok());
  EXPECT_EQ(gray->type(), CV_8UC1);
}

TEST(ImageFromProto, RefusesInconsistentRawBuffers) {
  FrameLimits limits;
  v1::Image image;
  v1::RawImage* raw = image.mutable_raw();
  raw->set_width(4);
  raw->set_height(3);
  raw->set_format(v1::PIXEL_FORMAT_BGR8);
  raw->set_data(std::string(35, '\0'));
  ExpectInvalid(ImageFromProto(image, limits, "frame.image").status(),
                "frame.image.raw.data has 35 bytes");
  raw->set_data(std::string(36, '\0'));
  raw->set_format(v1::PIXEL_FORMAT_UNSPECIFIED);
  ExpectInvalid(ImageFromProto(image, limits, "frame.image").status(), "PIXEL_FORMAT_UNSPECIFIED");
  raw->set_format(v1::PIXEL_FORMAT_BGR8);
  raw->set_row_stride_bytes(5);
  ExpectInvalid(ImageFromProto(image, limits, "frame.image").status(), "row_stride_bytes is 5");
  raw->set_row_stride_bytes(0);
  raw->set_width(0);
  ExpectInvalid(ImageFromProto(image, limits, "frame.image").status(), "is empty (0x3 px)");
  raw->set_width(5000);
  raw->set_height(10);
  ExpectInvalid(ImageFromProto(image, limits, "frame.image").status(),
                "frame.image.raw is 5000x10 px");
}

TEST(FrameFromProto, FillsDefaultsAndValidatesEveryPart) {
  FrameLimits limits;
  v1::Frame frame;
  frame.mutable_image()->set_encoded(testing::ReadFileBytes(testing::SamplePath("box.png")));
  auto f = FrameFromProto(frame, limits, 123456);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->camera_id, "default");
  EXPECT_EQ(f->timestamp_ns, 123456);  // the receive time stands in for 0
  EXPECT_FALSE(f->robot_pose.has_value());
  EXPECT_FALSE(f->calibration.has_value());

  frame.set_camera_id("front");
  frame.set_timestamp_ns(99);
  frame.mutable_robot_pose()->set_x_m(2.5);
  frame.mutable_calibration()->set_fx(400);
  frame.mutable_calibration()->set_fy(400);
  auto g = FrameFromProto(frame, limits, 123456);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  EXPECT_EQ(g->camera_id, "front");
  EXPECT_EQ(g->timestamp_ns, 99);
  ASSERT_TRUE(g->robot_pose.has_value());
  EXPECT_EQ(g->robot_pose->x_m, 2.5);
  ASSERT_TRUE(g->calibration.has_value());

  v1::Frame nan_pose = frame;
  nan_pose.mutable_robot_pose()->set_pitch_rad(kNaN);
  ExpectInvalid(FrameFromProto(nan_pose, limits, 0).status(), "frame.robot_pose.pitch_rad is NaN");
  v1::Frame negative = frame;
  negative.set_timestamp_ns(-5);
  ExpectInvalid(FrameFromProto(negative, limits, 0).status(), "frame.timestamp_ns is -5");
  v1::Frame bad_calibration = frame;
  bad_calibration.mutable_calibration()->set_fy(0);
  ExpectInvalid(FrameFromProto(bad_calibration, limits, 0).status(), "frame.calibration");
}

TEST(ValidateGestureOnFrame, NamesTheField) {
  Frame frame;
  frame.image = cv::Mat(100, 200, CV_8UC3);
  EXPECT_TRUE(ValidateGestureOnFrame({{10, 10}, {100, 10}, {100, 90}}, frame).ok());
  ExpectInvalid(ValidateGestureOnFrame({{10, 10}, {500, 10}, {100, 90}}, frame), "gesture: ");
  // A bow tie: self-intersecting.
  ExpectInvalid(ValidateGestureOnFrame({{10, 10}, {90, 90}, {90, 10}, {10, 90}}, frame),
                "gesture: ");
}

TEST(ToProto, DetectionAndObjectCarryEveryField) {
  Detection d;
  d.object_id = 4;
  d.name = "box";
  d.confidence = 0.75;
  d.polygon = {{1, 2}, {3, 4}, {5, 6}};
  d.frame_from_view = Homography(1, 2, 3, 4, 5, 6, 7, 8, 9);
  d.view_id = 2;
  d.num_inliers = 30;
  d.num_matches = 40;
  v1::Detection pd;
  DetectionToProto(d, &pd);
  EXPECT_EQ(pd.object_id(), 4);
  EXPECT_EQ(pd.name(), "box");
  EXPECT_EQ(pd.confidence(), 0.75);
  ASSERT_EQ(pd.polygon().points_size(), 3);
  EXPECT_EQ(pd.polygon().points(2).y(), 6);
  ASSERT_EQ(pd.frame_from_view().m_size(), 9);
  EXPECT_EQ(pd.frame_from_view().m(5), 6);   // row-major
  EXPECT_EQ(pd.frame_from_teach().m(0), 1);  // identity by default
  EXPECT_EQ(pd.view_id(), 2);
  EXPECT_EQ(pd.num_inliers(), 30);
  EXPECT_EQ(pd.source(), v1::REACQUIRED);
  EXPECT_FALSE(pd.bridged());
  d.source = DetectionSource::kTracked;
  d.bridged = true;
  DetectionToProto(d, &pd);
  EXPECT_EQ(pd.source(), v1::TRACKED);
  EXPECT_TRUE(pd.bridged());

  Object o;
  o.id = 9;
  o.name = "crate";
  o.created_ns = 77;
  View v;
  v.id = 1;
  v.from_user = true;
  v.points = {{1, 1}, {2, 2}};
  v.gesture = {{0, 0}, {5, 0}, {5, 5}};
  Pose6D pose;
  pose.yaw_rad = 1.5;
  v.robot_pose = pose;
  o.views = {v};
  o.world = WorldEstimate{1, 2, 3, 0.5};
  v1::ObjectInfo info;
  ObjectToProto(o, &info, 12);
  EXPECT_EQ(info.id(), 9);
  EXPECT_EQ(info.num_views(), 1);
  EXPECT_EQ(info.num_keypoints(), 2);
  EXPECT_EQ(info.created_ns(), 77);
  EXPECT_FALSE(info.has_last_seen());
  ASSERT_TRUE(info.has_world());
  EXPECT_EQ(info.world().heading_rad(), 0.5);
  ASSERT_EQ(info.views_size(), 1);
  EXPECT_TRUE(info.views(0).from_user());
  EXPECT_EQ(info.views(0).robot_pose().yaw_rad(), 1.5);
  EXPECT_EQ(info.views(0).gesture().points_size(), 3);
}

}  // namespace
}  // namespace reacq::server
