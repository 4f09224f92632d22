// The service end to end in one process: a ReacqServer on 127.0.0.1:0, called through a real
// gRPC stub. Geometry is checked against synthetic frames with a known ground truth (the box of
// samples/box.png under a known similarity transform).
#include "server/server.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <new>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>
#include <thread>

#include "core/tracking/backend.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "server/store/sqlite_object_store.h"
#include "tests/server/test_util.h"

namespace reacq {
namespace {

using testing::ContextWithDeadline;
using testing::DetectRequestFor;
using testing::FromProto;
using ::testing::HasSubstr;
using testing::MaxCornerError;
using testing::TeachRequestFor;
using testing::WarpedBox;

using DetectStream = grpc::ClientReaderWriter<v1::DetectRequest, v1::DetectResponse>;

// CPU time of every thread of this process (the client and the in-process server), ms.
double ProcessCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) / 1e6;
}

const std::string& BoxPng() {
  static const std::string* bytes =
      new std::string(testing::ReadFileBytes(testing::SamplePath("box.png")));
  return *bytes;
}

// A frame of the box at 0.8 scale, rotated 10 degrees: the workhorse of these tests.
const testing::SyntheticFrame& SceneFrame() {
  static const testing::SyntheticFrame* frame =
      new testing::SyntheticFrame(WarpedBox(0.8, 10, 240, 180));
  return *frame;
}
const std::string& ScenePng() {
  static const std::string* bytes = new std::string(testing::EncodePng(SceneFrame().image));
  return *bytes;
}

class ServerTest : public ::testing::Test {
 protected:
  void StartServer(const server::ServerOptions& options = testing::TestServerOptions(),
                   ObjectStore* store = nullptr) {
    server_ = testing::TestServer::Start(options, store ? store : &store_);
  }
  v1::Reacquisition::Stub& stub() { return *server_->stub; }
  server::ServerStats stats() { return server_->server->stats(); }

  v1::TeachResponse TeachBox(const std::string& name = "box") {
    v1::TeachResponse response;
    auto context = ContextWithDeadline();
    const grpc::Status status = stub().Teach(
        context.get(), TeachRequestFor(BoxPng(), testing::BoxGesture(), name), &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response;
  }

  grpc::Status Teach(const v1::TeachRequest& request, v1::TeachResponse* response = nullptr) {
    v1::TeachResponse ignored;
    auto context = ContextWithDeadline();
    return stub().Teach(context.get(), request, response ? response : &ignored);
  }

  // One lockstep round trip on an open stream.
  static bool RoundTrip(DetectStream* stream, const v1::DetectRequest& request,
                        v1::DetectResponse* response) {
    return stream->Write(request) && stream->Read(response);
  }

  testing::RecordingStore store_;
  std::unique_ptr<testing::TestServer> server_;
};

void ExpectStatus(const grpc::Status& status, grpc::StatusCode code, const std::string& fragment) {
  EXPECT_EQ(status.error_code(), code) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr(fragment));
}

TEST(WorstCaseRssBytesTest, CountsTheStaticSceneKeyframes) {
  // docs/MEMORY.md: new_view_static_keyframes K keeps, per tracked camera, K frames' keypoints.
  server::ServerLimits limits;
  EngineOptions engine = EngineOptions::Defaults();
  ASSERT_EQ(engine.augmentation.new_view_static_keyframes, 8);
  engine.augmentation.new_view_static_keyframes = 0;
  const int64_t off = server::WorstCaseRssBytes(limits, engine, 2, 0);
  engine.augmentation.new_view_static_keyframes = 3;
  EXPECT_NEAR(static_cast<double>(server::WorstCaseRssBytes(limits, engine, 2, 0) - off),
              static_cast<double>(engine.track.max_cameras) * 3 * engine.features.max_features *
                  server::kKeyframeBytesPerKeypoint,
              2);
  engine.track.enabled = false;  // no camera state, no keyframes
  engine.augmentation.new_view_static_keyframes = 0;
  const int64_t untracked = server::WorstCaseRssBytes(limits, engine, 2, 0);
  engine.augmentation.new_view_static_keyframes = 3;
  EXPECT_EQ(server::WorstCaseRssBytes(limits, engine, 2, 0), untracked);
}

TEST(WorstCaseRssBytesTest, CountsEachTracksStateAndTheCsrtModels) {
  // docs/MEMORY.md: at most track_max_per_camera tracks per tracked camera, each with its
  // appearance patches and points, and a CSRT model with track_method = csrt.
  server::ServerLimits limits;
  EngineOptions engine = EngineOptions::Defaults();
  ASSERT_EQ(engine.track.method, "lk");
  const auto bound = [&] { return static_cast<double>(server::WorstCaseRssBytes(limits, engine, 2, 0)); };
  const double lk = bound();
  const int per_camera = engine.track.max_per_camera;
  engine.track.max_per_camera = 1;
  const double one = bound();
  EXPECT_NEAR(lk - one,
              static_cast<double>(engine.track.max_cameras) * (per_camera - 1) *
                  (server::kTrackStateBytes + 24.0 * engine.track.max_points +
                   static_cast<double>(server::kRingPointBytes) * engine.track.ring_max_points),
              2);
  engine.track.max_per_camera = per_camera;
  engine.track.method = "csrt";
  const int64_t side = engine.features.max_working_side_px;
  const double px = static_cast<double>(std::min<int64_t>(limits.max_image_width_px, side) *
                                        std::min<int64_t>(limits.max_image_height_px, side));
  EXPECT_NEAR(bound() - lk,
              static_cast<double>(engine.track.max_cameras) *
                  (per_camera * BackendFor("csrt").BytesPerTrack() +
                   BackendFor("csrt").FrameBytesPerPixel() * px),
              2);
  engine.track.enabled = false;
  const double off = bound();
  engine.track.max_per_camera = 1000;
  EXPECT_EQ(bound(), off) << "no tracks, no track state";
}

// ---- Teach, Detect, QueryByName ----------------------------------------------------------------

TEST(WorstCaseRssBytesTest, CountsTheFrameEachTrackedCameraKeeps) {
  // docs/MEMORY.md: with tracks on, each of at most track_max_cameras cameras keeps its last
  // frame and the at most 2 frames its tracks sit on (copies or pyramids of frames within
  // max_working_side_px and within the largest image), counted at kTrackBytesPerPixel.
  server::ServerLimits limits;
  EngineOptions engine = EngineOptions::Defaults();
  ASSERT_TRUE(engine.track.enabled);
  engine.augmentation.new_view_static_keyframes = 0;  // its own term: the test below
  engine.track.enabled = false;
  const int64_t untracked = server::WorstCaseRssBytes(limits, engine, 2, 0);
  engine.track.enabled = true;
  const int64_t side = engine.features.max_working_side_px;
  const int64_t px = std::min<int64_t>(limits.max_image_width_px, side) *
                     std::min<int64_t>(limits.max_image_height_px, side);
  // Each track's own state: its own term (CountsEachTracksStateAndTheCsrtModels).
  const double per_camera_tracks =
      engine.track.max_per_camera *
      (server::kTrackStateBytes + 24.0 * engine.track.max_points +
       static_cast<double>(server::kRingPointBytes) * engine.track.ring_max_points);
  // And each of the 2 workers' Detects its own frame's pyramid, and the normalised pair a track's
  // fallback builds.
  ASSERT_GT(engine.track.normalise_window_px, 0);
  const double workers_pyramids =
      2.0 * (server::kDetectPyramidBytesPerPixel + server::kNormaliseBytesPerPixel) * px;
  EXPECT_NEAR(static_cast<double>(server::WorstCaseRssBytes(limits, engine, 2, 0) - untracked),
              engine.track.max_cameras *
                      (static_cast<double>(server::kTrackBytesPerPixel * px) + per_camera_tracks) +
                  workers_pyramids,
              2);
  engine.track.max_cameras = 1;
  EXPECT_NEAR(static_cast<double>(server::WorstCaseRssBytes(limits, engine, 2, 0) - untracked),
              static_cast<double>(server::kTrackBytesPerPixel * px) + per_camera_tracks +
                  workers_pyramids,
              2);
  engine.track.normalise_window_px = 0;  // no fallback, no normalised pair
  EXPECT_NEAR(static_cast<double>(server::WorstCaseRssBytes(limits, engine, 2, 0) - untracked),
              static_cast<double>(server::kTrackBytesPerPixel * px) + per_camera_tracks +
                  2.0 * server::kDetectPyramidBytesPerPixel * px,
              2);
}

TEST_F(ServerTest, TeachReturnsTheObjectStoredBeforeTheAcknowledgement) {
  StartServer();
  const v1::TeachResponse r = TeachBox();
  EXPECT_EQ(r.object().id(), 1);
  EXPECT_EQ(r.object().name(), "box");
  EXPECT_EQ(r.object().num_views(), 1);
  EXPECT_GT(r.num_keypoints(), 100);
  EXPECT_EQ(r.object().num_keypoints(), r.num_keypoints());
  EXPECT_EQ(r.view_id(), 1);
  ASSERT_EQ(r.object().views_size(), 1);
  EXPECT_TRUE(r.object().views(0).from_user());
  EXPECT_EQ(r.object().views(0).camera_id(), "default");
  EXPECT_EQ(r.object().views(0).image_width(), 324);
  EXPECT_EQ(store_.num_objects_inserted(), 1);
  EXPECT_TRUE(store_.HasView(1, 1));
}

TEST_F(ServerTest, DetectStreamFindsTheBoxWithAccurateCorners) {
  StartServer();
  TeachBox();
  auto context = ContextWithDeadline();
  std::unique_ptr<DetectStream> stream = stub().Detect(context.get());
  const std::vector<testing::SyntheticFrame> frames = {WarpedBox(0.8, 10, 240, 180),
                                                       WarpedBox(0.9, -20, 220, 170, 480, 360, 2)};
  uint64_t last_frame_id = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    v1::DetectResponse response;
    ASSERT_TRUE(RoundTrip(stream.get(),
                          DetectRequestFor(testing::EncodePng(frames[i].image), 10 + i, "front"),
                          &response));
    EXPECT_EQ(response.sequence(), 10 + i);
    EXPECT_EQ(response.camera_id(), "front");
    EXPECT_GT(response.frame_id(), last_frame_id);
    last_frame_id = response.frame_id();
    EXPECT_GT(response.timestamp_ns(), 0);  // the receive time stands in for the missing one
    EXPECT_EQ(response.image_width(), 480);
    EXPECT_EQ(response.image_height(), 360);
    EXPECT_EQ(response.frames_dropped(), 0u);
    EXPECT_GT(response.num_frame_features(), 0);
    ASSERT_EQ(response.detections_size(), 1) << "frame " << i;
    const v1::Detection& d = response.detections(0);
    EXPECT_EQ(d.object_id(), 1);
    EXPECT_EQ(d.name(), "box");
    EXPECT_GT(d.confidence(), 0.2);
    EXPECT_LE(d.confidence(), 1.0);  // the wire contract: a share in [0, 1]
    EXPECT_LT(MaxCornerError(FromProto(d.polygon()), frames[i].box_polygon), 4.0) << "frame " << i;
    EXPECT_EQ(d.frame_from_view().m_size(), 9);
    EXPECT_EQ(d.view_id(), 1);
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
}

TEST_F(ServerTest, QueryByNameExactCaseInsensitiveAndClosestNames) {
  StartServer();
  TeachBox("Tire Pallet");
  {
    auto context = ContextWithDeadline();
    auto stream = stub().Detect(context.get());
    v1::DetectRequest request = DetectRequestFor(ScenePng(), 1, "dock-camera");
    request.mutable_frame()->set_timestamp_ns(1234567890);
    request.mutable_frame()->mutable_robot_pose()->set_x_m(3.5);
    request.mutable_frame()->mutable_robot_pose()->set_yaw_rad(0.25);
    v1::DetectResponse response;
    ASSERT_TRUE(RoundTrip(stream.get(), request, &response));
    ASSERT_EQ(response.detections_size(), 1);
    stream->WritesDone();
    ASSERT_TRUE(stream->Finish().ok());
  }
  for (const char* name : {"Tire Pallet", "tire pallet", "  TIRE PALLET "}) {
    v1::QueryByNameRequest request;
    request.set_name(name);
    v1::ObjectInfo info;
    auto context = ContextWithDeadline();
    ASSERT_TRUE(stub().QueryByName(context.get(), request, &info).ok()) << name;
    EXPECT_EQ(info.id(), 1);
    EXPECT_EQ(info.name(), "Tire Pallet");
    EXPECT_EQ(info.num_views(), 1);
    EXPECT_EQ(info.views_size(), 1);
    ASSERT_TRUE(info.has_last_seen());
    EXPECT_EQ(info.last_seen().camera_id(), "dock-camera");
    EXPECT_EQ(info.last_seen().timestamp_ns(), 1234567890);
    EXPECT_LT(MaxCornerError(FromProto(info.last_seen().polygon()), SceneFrame().box_polygon), 4);
    ASSERT_TRUE(info.has_world());
    EXPECT_EQ(info.world().x_m(), 3.5);
    EXPECT_NEAR(info.world().heading_rad(), 0.25, 1e-9);  // uncalibrated: the robot's yaw
  }
  v1::QueryByNameRequest request;
  request.set_name("tire palet");
  v1::ObjectInfo info;
  auto context = ContextWithDeadline();
  ExpectStatus(stub().QueryByName(context.get(), request, &info), grpc::StatusCode::NOT_FOUND,
               "closest: 'Tire Pallet'");
}

// ---- bad input: every case with its code, and the server keeps serving ------------------------

struct BadTeach {
  std::string label;
  std::function<void(v1::TeachRequest*)> spoil;
  grpc::StatusCode code;
  std::string fragment;
};

TEST_F(ServerTest, BadTeachRequestsGetTheirCodeAndTheServerKeepsServing) {
  server::ServerOptions options = testing::TestServerOptions();
  options.limits.max_image_width_px = 400;
  options.limits.max_image_height_px = 300;
  StartServer(options);
  ASSERT_EQ(TeachBox("box").object().id(), 1);
  const std::string scene = testing::ReadFileBytes(testing::SamplePath("box_in_scene.png"));
  const std::string flat = testing::EncodePng(cv::Mat(200, 200, CV_8UC3, cv::Scalar::all(128)));
  const double nan = std::nan("");
  const std::vector<BadTeach> cases = {
      {"missing name", [](v1::TeachRequest* r) { r->set_name(""); },
       grpc::StatusCode::INVALID_ARGUMENT, "name is missing"},
      {"blank name", [](v1::TeachRequest* r) { r->set_name("   "); },
       grpc::StatusCode::INVALID_ARGUMENT, "name is missing"},
      {"no frame", [](v1::TeachRequest* r) { r->clear_frame(); },
       grpc::StatusCode::INVALID_ARGUMENT, "no frame"},
      {"empty image",
       [](v1::TeachRequest* r) { r->mutable_frame()->mutable_image()->set_encoded(""); },
       grpc::StatusCode::INVALID_ARGUMENT, "frame.image.encoded is empty"},
      {"no image", [](v1::TeachRequest* r) { r->mutable_frame()->clear_image(); },
       grpc::StatusCode::INVALID_ARGUMENT, "frame.image is missing"},
      {"undecodable image",
       [](v1::TeachRequest* r) {
         r->mutable_frame()->mutable_image()->set_encoded(std::string(5000, '\x42'));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "not JPEG or PNG"},
      {"image over the size limit",
       [&](v1::TeachRequest* r) { r->mutable_frame()->mutable_image()->set_encoded(scene); },
       grpc::StatusCode::INVALID_ARGUMENT, "512x384 px; this server accepts at most 400x300"},
      {"raw image over the size limit",
       [](v1::TeachRequest* r) {
         v1::RawImage* raw = r->mutable_frame()->mutable_image()->mutable_raw();
         raw->set_width(401);
         raw->set_height(10);
         raw->set_format(v1::PIXEL_FORMAT_GRAY8);
         raw->set_data(std::string(4010, '\0'));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "401x10 px"},
      {"raw buffer of the wrong size",
       [](v1::TeachRequest* r) {
         v1::RawImage* raw = r->mutable_frame()->mutable_image()->mutable_raw();
         raw->set_width(100);
         raw->set_height(100);
         raw->set_format(v1::PIXEL_FORMAT_BGR8);
         raw->set_data(std::string(100, '\0'));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "frame.image.raw.data has 100 bytes"},
      {"polygon of two points",
       [](v1::TeachRequest* r) { r->mutable_gesture()->mutable_points()->DeleteSubrange(2, 2); },
       grpc::StatusCode::INVALID_ARGUMENT, "gesture has 2 point(s)"},
      {"polygon with NaN",
       [&](v1::TeachRequest* r) { r->mutable_gesture()->mutable_points(1)->set_y(nan); },
       grpc::StatusCode::INVALID_ARGUMENT, "gesture.points[1].y is NaN"},
      {"self-intersecting polygon",
       [](v1::TeachRequest* r) {
         testing::SetGesture({{10, 10}, {300, 200}, {300, 10}, {10, 200}}, r->mutable_gesture());
       },
       grpc::StatusCode::INVALID_ARGUMENT, "gesture: "},
      {"polygon outside the image",
       [](v1::TeachRequest* r) {
         testing::SetGesture({{10, 10}, {900, 10}, {900, 200}, {10, 200}}, r->mutable_gesture());
       },
       grpc::StatusCode::INVALID_ARGUMENT, "gesture: "},
      {"NaN pose",
       [&](v1::TeachRequest* r) { r->mutable_frame()->mutable_robot_pose()->set_x_m(nan); },
       grpc::StatusCode::INVALID_ARGUMENT, "frame.robot_pose.x_m is NaN"},
      {"bad calibration",
       [](v1::TeachRequest* r) { r->mutable_frame()->mutable_calibration()->set_fx(-3); },
       grpc::StatusCode::INVALID_ARGUMENT, "frame.calibration"},
      {"duplicate name", [](v1::TeachRequest*) {}, grpc::StatusCode::ALREADY_EXISTS,
       "an object named 'box' already exists (id 1)"},
      {"duplicate name in another case", [](v1::TeachRequest* r) { r->set_name("BOX"); },
       grpc::StatusCode::ALREADY_EXISTS, "already exists"},
      {"add a view to an unknown object",
       [](v1::TeachRequest* r) {
         r->set_name("crate");
         r->set_add_view_to_existing(true);
       },
       grpc::StatusCode::NOT_FOUND, "no object named 'crate'"},
      {"unknown frame reference",
       [](v1::TeachRequest* r) {
         r->mutable_frame_ref()->set_camera_id("tablet");
         r->mutable_frame_ref()->set_frame_id(77);
       },
       grpc::StatusCode::NOT_FOUND, "frame_ref: no recent frame of camera 'tablet'"},
      {"textureless region",
       [&](v1::TeachRequest* r) {
         r->set_name("wall");
         r->mutable_frame()->mutable_image()->set_encoded(flat);
         testing::SetGesture({{20, 20}, {180, 20}, {180, 180}, {20, 180}}, r->mutable_gesture());
       },
       grpc::StatusCode::FAILED_PRECONDITION, "keypoint"},
  };
  for (const BadTeach& c : cases) {
    SCOPED_TRACE(c.label);
    v1::TeachRequest request = TeachRequestFor(BoxPng(), testing::BoxGesture(), "box");
    c.spoil(&request);
    ExpectStatus(Teach(request), c.code, c.fragment);
  }
  // Still serving: a good teach works, and nothing of the refused ones was stored.
  v1::TeachResponse good;
  ASSERT_TRUE(Teach(TeachRequestFor(BoxPng(), testing::BoxGesture(), "second box"), &good).ok());
  EXPECT_EQ(good.object().id(), 2);
  EXPECT_EQ(store_.num_objects_inserted(), 2);
}

// Issue 12: a 5 MB TIFF took 9.6 s and 1.2 GB before being refused, a 40-byte WebP 0.8 GB.
// Every hostile image must be answered within 100 ms with < 50 MB of extra peak memory, as
// Teach and as a Detect frame, and the server must go on serving.
TEST_F(ServerTest, DecompressionBombsAndLyingHeadersAreRefusedBeforeDecoding) {
  StartServer();
  ASSERT_EQ(TeachBox("box").object().id(), 1);
  struct Bomb {
    std::string name;
    std::string bytes;
    std::string fragment;
  };
  const std::vector<Bomb> bombs = {
      {"TIFF 20000x20000 deflate", testing::TiffBomb(), "not JPEG or PNG"},
      {"WebP 16000x16000 lossless", testing::WebpBomb(), "not JPEG or PNG"},
      {"JPEG whose SOF says 65500x65500", testing::JpegWithFrameSize(65500, 65500),
       "65500x65500 px; this server accepts at most 4096x4096"},
      {"PNG whose IHDR says 65500x65500", testing::PngWithHeaderSize(65500, 65500),
       "65500x65500 px; this server accepts at most 4096x4096"},
      {"PNG whose IHDR says 4000x4000 over 16x16 data", testing::PngWithHeaderSize(4000, 4000),
       "frame.image"},
      {"PNG whose IHDR was edited (wrong CRC)", testing::PngWithHeaderSize(4000, 4000, false),
       "wrong CRC"},
      {"JPEG truncated before its frame header", testing::JpegWithFrameSize(16, 16).substr(0, 20),
       "no frame header"},
  };
  for (const Bomb& bomb : bombs) {
    SCOPED_TRACE(bomb.name);
    const int64_t rss_before = testing::CurrentRssBytes();
    testing::ResetPeakRss();
    // Two measures of each refusal, as Teach and as a Detect frame:
    // - the CPU time of this whole process (client and in-process server, every thread) during
    //   the round trip: what the refusal cost, blind to other programs sharing the cores (before
    //   issue 12 each bomb cost seconds of CPU decoding it);
    // - the wall time of the round trip, the best of up to 10 attempts (at least 3): on a loaded
    //   machine one attempt can wait for a core longer than the whole refusal takes.
    // Both must be < 100 ms; the CPU figure is the minimum over the attempts too (a gRPC poller
    // waking in another thread can add to one of them).
    double teach_ms = 1e9, detect_ms = 1e9, teach_cpu_ms = 1e9, detect_cpu_ms = 1e9;
    for (int attempt = 0; attempt < 10 && (attempt < 3 || teach_ms >= 100 || detect_ms >= 100);
         ++attempt) {
      auto t0 = std::chrono::steady_clock::now();
      double c0 = ProcessCpuMs();
      const grpc::Status taught =
          Teach(TeachRequestFor(bomb.bytes, testing::BoxGesture(), "bomb " + bomb.name));
      teach_cpu_ms = std::min(teach_cpu_ms, ProcessCpuMs() - c0);
      teach_ms = std::min(
          teach_ms,
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      ExpectStatus(taught, grpc::StatusCode::INVALID_ARGUMENT, bomb.fragment);
      t0 = std::chrono::steady_clock::now();
      c0 = ProcessCpuMs();
      auto context = ContextWithDeadline();
      std::unique_ptr<DetectStream> stream = stub().Detect(context.get());
      v1::DetectResponse response;
      ASSERT_TRUE(stream->Write(DetectRequestFor(bomb.bytes, 1)));
      EXPECT_FALSE(stream->Read(&response));
      const grpc::Status detected = stream->Finish();
      detect_cpu_ms = std::min(detect_cpu_ms, ProcessCpuMs() - c0);
      detect_ms = std::min(
          detect_ms,
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      ExpectStatus(detected, grpc::StatusCode::INVALID_ARGUMENT, bomb.fragment);
    }
    const double growth_mb = static_cast<double>(testing::PeakRssBytes() - rss_before) / 1e6;
    std::printf(
        "%-48s %7zu bytes: teach %.1f ms (CPU %.1f ms), detect %.1f ms (CPU %.1f ms), peak RSS "
        "growth %.1f MB\n",
        bomb.name.c_str(), bomb.bytes.size(), teach_ms, teach_cpu_ms, detect_ms, detect_cpu_ms,
        growth_mb);
    EXPECT_LT(teach_cpu_ms, 100.0);
    EXPECT_LT(detect_cpu_ms, 100.0);
    // Under a sanitizer (scripts/sanitize.sh sets the deadline scale) the wall time is not
    // meaningful: ASan alone made the 4000x4000-header PNG's refusal 415 ms of wall time for
    // 46 ms of CPU on a loaded machine. The CPU bound above still holds there.
    if (testing::DeadlineScale() == 1.0) {
      EXPECT_LT(teach_ms, 100.0);
      EXPECT_LT(detect_ms, 100.0);
    }
    EXPECT_LT(growth_mb, 50.0);
  }
  // Still serving, and nothing of the bombs was stored.
  EXPECT_EQ(TeachBox("second box").object().id(), 2);
  EXPECT_EQ(store_.num_objects_inserted(), 2);
}

// Issue 12: an exception in a worker (std::bad_alloc in SIFT) was std::terminate. Now the call
// that hit it fails (RESOURCE_EXHAUSTED for an allocation, INTERNAL otherwise) and the stream
// and the server go on.
TEST_F(ServerTest, AFaultFailsOnlyTheFrameOrTeachThatHitIt) {
  std::atomic<int> frame_fault{0}, teach_fault{0};  // 1 = std::bad_alloc, 2 = runtime_error
  server::ServerOptions options = testing::TestServerOptions();
  options.fault_hook = [&](const std::string& where) {
    const int fault = (where == "frame" ? frame_fault : teach_fault).exchange(0);
    if (fault == 1) throw std::bad_alloc();
    if (fault == 2) throw std::runtime_error("injected fault");
  };
  StartServer(options);
  ASSERT_EQ(TeachBox("box").object().id(), 1);
  teach_fault = 1;
  ExpectStatus(Teach(TeachRequestFor(BoxPng(), testing::BoxGesture(), "a")),
               grpc::StatusCode::RESOURCE_EXHAUSTED, "teach: the server ran out of memory");
  teach_fault = 2;
  ExpectStatus(Teach(TeachRequestFor(BoxPng(), testing::BoxGesture(), "b")),
               grpc::StatusCode::INTERNAL, "teach: internal error: injected fault");
  EXPECT_EQ(TeachBox("c").object().id(), 2);

  auto context = ContextWithDeadline();
  std::unique_ptr<DetectStream> stream = stub().Detect(context.get());
  for (uint64_t seq = 1; seq <= 4; ++seq) {
    if (seq == 2) frame_fault = 1;
    if (seq == 3) frame_fault = 2;
    v1::DetectResponse response;
    ASSERT_TRUE(RoundTrip(stream.get(), DetectRequestFor(ScenePng(), seq), &response)) << seq;
    EXPECT_EQ(response.sequence(), seq);
    if (seq == 2 || seq == 3) {
      EXPECT_EQ(response.error_code(),
                seq == 2 ? grpc::StatusCode::RESOURCE_EXHAUSTED : grpc::StatusCode::INTERNAL);
      EXPECT_THAT(response.error_message(),
                  HasSubstr(seq == 2 ? "out of memory" : "injected fault"));
      EXPECT_EQ(response.detections_size(), 0);
      EXPECT_EQ(response.frame_id(), 0u);
    } else {
      EXPECT_EQ(response.error_code(), 0);
      ASSERT_GE(response.detections_size(), 1) << seq;
      EXPECT_LT(
          MaxCornerError(FromProto(response.detections(0).polygon()), SceneFrame().box_polygon),
          5.0);
    }
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_EQ(stats().frames_failed, 2);
  EXPECT_EQ(stats().frames_processed, 2);
}

// Issue 12: Teach ran on gRPC's threads without a bound. It now runs on the worker pool behind
// an admission bound; over it, RESOURCE_EXHAUSTED at once.
TEST_F(ServerTest, TeachCallsOverTheBoundAreResourceExhausted) {
  std::atomic<bool> release{false};
  std::atomic<int> inside{0};
  server::ServerOptions options = testing::TestServerOptions();
  options.limits.max_concurrent_teach = 1;
  options.fault_hook = [&](const std::string& where) {
    if (where != "teach") return;
    ++inside;
    while (!release) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  };
  StartServer(options);
  std::thread first(
      [&] { EXPECT_TRUE(Teach(TeachRequestFor(BoxPng(), testing::BoxGesture(), "first")).ok()); });
  ASSERT_TRUE(testing::WaitFor([&] { return inside.load() == 1; }));
  const auto t0 = std::chrono::steady_clock::now();
  ExpectStatus(Teach(TeachRequestFor(BoxPng(), testing::BoxGesture(), "second")),
               grpc::StatusCode::RESOURCE_EXHAUSTED,
               "too many concurrent Teach calls: 1 running or waiting, the limit is 1");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
  release = true;
  first.join();
  EXPECT_TRUE(Teach(TeachRequestFor(BoxPng(), testing::BoxGesture(), "third")).ok());
}

// Frames waiting in all streams together are bounded in bytes; every frame is answered or
// counted as dropped.
TEST_F(ServerTest, QueuedFramesAreBoundedInBytesAndEveryFrameIsAccounted) {
  server::ServerOptions options = testing::TestServerOptions();
  options.limits.max_queued_bytes = 1024 * 1024;
  options.limits.queue_depth = 100;
  options.fault_hook = [](const std::string& where) {
    if (where == "frame") std::this_thread::sleep_for(std::chrono::milliseconds(150));
  };
  StartServer(options);
  cv::Mat noise(400, 400, CV_8UC3);
  cv::randu(noise, 0, 256);
  const std::string big = testing::EncodePng(noise);  // ~480 kB: two fit in the budget
  ASSERT_GT(big.size(), 400000u);
  auto context = ContextWithDeadline();
  std::unique_ptr<DetectStream> stream = stub().Detect(context.get());
  constexpr int kFrames = 12;
  for (int i = 1; i <= kFrames; ++i) ASSERT_TRUE(stream->Write(DetectRequestFor(big, i)));
  stream->WritesDone();
  v1::DetectResponse response;
  int answered = 0;
  uint64_t dropped_total = 0;
  while (stream->Read(&response)) {
    ++answered;
    dropped_total = response.frames_dropped_total();
  }
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_GT(dropped_total, 0u);
  EXPECT_EQ(answered + static_cast<int>(dropped_total), kFrames);
  EXPECT_EQ(stats().frames_dropped, static_cast<int64_t>(dropped_total));
}

TEST_F(ServerTest, OversizedMessagesAreResourceExhausted) {
  server::ServerOptions options = testing::TestServerOptions();
  options.limits.max_message_bytes = 20 * 1024;  // box.png is ~50 kB
  StartServer(options);
  ExpectStatus(Teach(TeachRequestFor(BoxPng(), testing::BoxGesture(), "box")),
               grpc::StatusCode::RESOURCE_EXHAUSTED, "");
  v1::ListObjectsResponse list;
  auto context = ContextWithDeadline();
  EXPECT_TRUE(stub().ListObjects(context.get(), {}, &list).ok());
}

TEST_F(ServerTest, ObjectManagementAndItsErrors) {
  StartServer();
  TeachBox("box");
  TeachBox("crate");
  auto call = [&](auto method, const auto& request, auto* response) {
    auto context = ContextWithDeadline();
    return (stub().*method)(context.get(), request, response);
  };
  v1::ObjectInfo info;
  v1::GetObjectRequest get;
  get.set_id(2);
  ASSERT_TRUE(call(&v1::Reacquisition::Stub::GetObject, get, &info).ok());
  EXPECT_EQ(info.name(), "crate");
  EXPECT_EQ(info.views_size(), 1);
  get.set_id(42);
  ExpectStatus(call(&v1::Reacquisition::Stub::GetObject, get, &info), grpc::StatusCode::NOT_FOUND,
               "no object with id 42");
  get.set_id(0);
  ExpectStatus(call(&v1::Reacquisition::Stub::GetObject, get, &info),
               grpc::StatusCode::INVALID_ARGUMENT, "id is 0 (missing)");

  v1::RenameObjectRequest rename;
  rename.set_id(2);
  rename.set_new_name("Box");
  ExpectStatus(call(&v1::Reacquisition::Stub::RenameObject, rename, &info),
               grpc::StatusCode::ALREADY_EXISTS, "'box' already exists");
  rename.set_new_name("");
  ExpectStatus(call(&v1::Reacquisition::Stub::RenameObject, rename, &info),
               grpc::StatusCode::INVALID_ARGUMENT, "new_name is missing");
  rename.set_id(42);
  rename.set_new_name("x");
  ExpectStatus(call(&v1::Reacquisition::Stub::RenameObject, rename, &info),
               grpc::StatusCode::NOT_FOUND, "42");
  rename.set_id(2);
  rename.set_new_name("pallet");
  ASSERT_TRUE(call(&v1::Reacquisition::Stub::RenameObject, rename, &info).ok());
  EXPECT_EQ(info.name(), "pallet");

  v1::QueryByNameRequest query;
  query.set_name("");
  ExpectStatus(call(&v1::Reacquisition::Stub::QueryByName, query, &info),
               grpc::StatusCode::INVALID_ARGUMENT, "name is missing");

  v1::DeleteObjectRequest del;
  del.set_id(42);
  v1::DeleteObjectResponse deleted;
  ExpectStatus(call(&v1::Reacquisition::Stub::DeleteObject, del, &deleted),
               grpc::StatusCode::NOT_FOUND, "42");
  del.set_id(1);
  ASSERT_TRUE(call(&v1::Reacquisition::Stub::DeleteObject, del, &deleted).ok());
  EXPECT_EQ(deleted.object().name(), "box");
  v1::ListObjectsResponse list;
  ASSERT_TRUE(call(&v1::Reacquisition::Stub::ListObjects, v1::ListObjectsRequest(), &list).ok());
  ASSERT_EQ(list.objects_size(), 1);
  EXPECT_EQ(list.objects(0).name(), "pallet");
  EXPECT_EQ(list.objects(0).views_size(), 0);  // lists carry counts, not views
  EXPECT_EQ(list.objects(0).num_views(), 1);

  v1::RegisterCameraRequest camera;
  camera.set_camera_id("front");
  v1::RegisterCameraResponse registered;
  ExpectStatus(call(&v1::Reacquisition::Stub::RegisterCamera, camera, &registered),
               grpc::StatusCode::INVALID_ARGUMENT, "calibration is missing");
  camera.mutable_calibration()->set_fx(-1);
  camera.mutable_calibration()->set_fy(500);
  ExpectStatus(call(&v1::Reacquisition::Stub::RegisterCamera, camera, &registered),
               grpc::StatusCode::INVALID_ARGUMENT, "fx");
  camera.mutable_calibration()->set_fx(500);
  camera.mutable_calibration()->set_cx(240);
  camera.mutable_calibration()->set_cy(180);
  EXPECT_TRUE(call(&v1::Reacquisition::Stub::RegisterCamera, camera, &registered).ok());
}

struct BadFrame {
  std::string label;
  std::function<void(v1::Frame*)> spoil;
  std::string fragment;
};

TEST_F(ServerTest, BadFramesEndTheirStreamWithInvalidArgumentOthersContinue) {
  server::ServerOptions options = testing::TestServerOptions();
  options.limits.max_image_width_px = 500;
  options.limits.max_image_height_px = 500;
  StartServer(options);
  TeachBox();
  const std::string scene = testing::ReadFileBytes(testing::SamplePath("box_in_scene.png"));
  const std::vector<BadFrame> cases = {
      {"undecodable", [](v1::Frame* f) { f->mutable_image()->set_encoded("GIF89a garbage"); },
       "not JPEG or PNG"},
      {"empty", [](v1::Frame* f) { f->mutable_image()->set_encoded(""); }, "is empty"},
      {"over the size limit", [&](v1::Frame* f) { f->mutable_image()->set_encoded(scene); },
       "512x384 px; this server accepts at most 500x500"},
      {"NaN pose", [](v1::Frame* f) { f->mutable_robot_pose()->set_yaw_rad(std::nan("")); },
       "frame.robot_pose.yaw_rad is NaN"},
  };
  // A healthy stream stays open across the bad ones.
  auto healthy_context = ContextWithDeadline();
  auto healthy = stub().Detect(healthy_context.get());
  uint64_t healthy_sequence = 0;
  for (const BadFrame& c : cases) {
    SCOPED_TRACE(c.label);
    auto context = ContextWithDeadline();
    auto stream = stub().Detect(context.get());
    v1::DetectResponse response;
    ASSERT_TRUE(RoundTrip(stream.get(), DetectRequestFor(ScenePng(), 1), &response));
    EXPECT_EQ(response.detections_size(), 1);
    v1::DetectRequest bad = DetectRequestFor(ScenePng(), 2);
    c.spoil(bad.mutable_frame());
    stream->Write(bad);
    EXPECT_FALSE(stream->Read(&response));
    const grpc::Status status = stream->Finish();
    ExpectStatus(status, grpc::StatusCode::INVALID_ARGUMENT, "frame sequence 2: ");
    EXPECT_THAT(status.error_message(), HasSubstr(c.fragment));

    ASSERT_TRUE(
        RoundTrip(healthy.get(), DetectRequestFor(ScenePng(), ++healthy_sequence), &response));
    EXPECT_EQ(response.detections_size(), 1);
  }
  healthy->WritesDone();
  EXPECT_TRUE(healthy->Finish().ok());
}

// ---- streams: concurrency, limits, slow readers, deadlines --------------------------------------

TEST_F(ServerTest, TwoConcurrentStreamsEachGetTheirOwnResultsInOrder) {
  StartServer();
  TeachBox();
  const std::vector<testing::SyntheticFrame> frames = {WarpedBox(0.8, 10, 240, 180, 480, 360, 11),
                                                       WarpedBox(0.7, -15, 200, 170, 480, 360, 12),
                                                       WarpedBox(0.9, 5, 250, 190, 480, 360, 13)};
  std::vector<std::string> pngs;
  for (const auto& f : frames) pngs.push_back(testing::EncodePng(f.image));
  std::atomic<int> failures{0};
  auto run = [&](const std::string& camera, bool reverse) {
    auto context = ContextWithDeadline();
    auto stream = stub().Detect(context.get());
    for (size_t k = 0; k < frames.size(); ++k) {
      const size_t i = reverse ? frames.size() - 1 - k : k;
      v1::DetectResponse response;
      if (!RoundTrip(stream.get(), DetectRequestFor(pngs[i], k + 1, camera), &response) ||
          response.camera_id() != camera || response.sequence() != k + 1 ||
          response.detections_size() != 1 ||
          MaxCornerError(FromProto(response.detections(0).polygon()), frames[i].box_polygon) >
              4.0) {
        ++failures;
      }
    }
    stream->WritesDone();
    if (!stream->Finish().ok()) ++failures;
  };
  std::thread left(run, "left", false);
  std::thread right(run, "right", true);
  left.join();
  right.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(stats().frames_processed, 6);
  EXPECT_EQ(stats().frames_dropped, 0);
}

TEST_F(ServerTest, StreamsOverTheLimitAreResourceExhaustedAndSlotsAreFreed) {
  server::ServerOptions options = testing::TestServerOptions();
  options.limits.max_detect_streams = 2;
  StartServer(options);
  TeachBox();
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<DetectStream>> streams;
  for (int i = 0; i < 2; ++i) {
    contexts.push_back(ContextWithDeadline());
    streams.push_back(stub().Detect(contexts.back().get()));
    v1::DetectResponse response;
    ASSERT_TRUE(RoundTrip(streams.back().get(), DetectRequestFor(ScenePng(), 1), &response));
  }
  {
    auto context = ContextWithDeadline();
    auto third = stub().Detect(context.get());
    third->Write(DetectRequestFor(ScenePng(), 1));
    v1::DetectResponse response;
    EXPECT_FALSE(third->Read(&response));
    ExpectStatus(third->Finish(), grpc::StatusCode::RESOURCE_EXHAUSTED,
                 "too many concurrent Detect streams: 2 open, the limit is 2");
  }
  EXPECT_EQ(stats().streams_refused, 1);
  streams[0]->WritesDone();
  EXPECT_TRUE(streams[0]->Finish().ok());
  ASSERT_TRUE(testing::WaitFor([&] { return stats().active_detect_streams == 1; }));
  auto context = ContextWithDeadline();
  auto again = stub().Detect(context.get());
  v1::DetectResponse response;
  EXPECT_TRUE(RoundTrip(again.get(), DetectRequestFor(ScenePng(), 1), &response));
  again->WritesDone();
  EXPECT_TRUE(again->Finish().ok());
  streams[1]->WritesDone();
  EXPECT_TRUE(streams[1]->Finish().ok());
}

// Small frames of seeded noise: quick to process, so that responses pile up faster than a
// client that does not read takes them.
std::string NoisePng(int width, int height, uint64_t seed) {
  cv::Mat image(height, width, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  return testing::EncodePng(image);
}

TEST_F(ServerTest, SlowReaderGetsDropsReportedWhileServerMemoryStaysBounded) {
  server::ServerOptions options = testing::TestServerOptions();
  options.limits.queue_depth = 2;
  StartServer(options);
  TeachBox();
  // A client that buffers little ahead of its reads (no BDP window growth), so that once its
  // window is full the server's writes wait for it.
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 1024);
  arguments.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  auto channel =
      grpc::CreateCustomChannel(server_->address, grpc::InsecureChannelCredentials(), arguments);
  auto slow_stub = v1::Reacquisition::NewStub(channel);
  auto context = ContextWithDeadline();
  auto stream = slow_stub->Detect(context.get());

  // A camera at ~16 fps, frames with the box: each response carries a detection (~300 bytes),
  // so that a few unread ones fill the reader's window while frames keep coming. It sends until
  // the server's writes have had to wait (however loaded the machine), then a few more.
  const std::string jpeg = testing::EncodeJpeg(WarpedBox(0.5, 10, 160, 120, 320, 240).image);
  int frames = 0;
  int after_wait = 0;
  while (after_wait < 10 && frames < 1000) {
    ASSERT_TRUE(stream->Write(DetectRequestFor(jpeg, static_cast<uint64_t>(++frames))));
    std::this_thread::sleep_for(std::chrono::milliseconds(60));
    if (stats().write_waits > 0) ++after_wait;
  }
  stream->WritesDone();
  // Only now does the slow reader read.
  std::vector<v1::DetectResponse> responses;
  v1::DetectResponse response;
  while (stream->Read(&response)) responses.push_back(response);
  ASSERT_TRUE(stream->Finish().ok());
  const int kFrames = frames;

  uint64_t dropped = 0;
  uint64_t last_sequence = 0;
  for (const v1::DetectResponse& r : responses) {
    EXPECT_GT(r.sequence(), last_sequence);  // in order, none twice
    last_sequence = r.sequence();
    dropped += r.frames_dropped();
    EXPECT_EQ(r.frames_dropped_total(), dropped);
  }
  // Every frame was either answered or reported dropped; the newest was answered.
  EXPECT_EQ(responses.size() + dropped, static_cast<size_t>(kFrames));
  EXPECT_GT(dropped, 0u);
  ASSERT_FALSE(responses.empty());
  EXPECT_EQ(last_sequence, static_cast<uint64_t>(kFrames));
  EXPECT_EQ(responses.back().detections_size(), 1);
  // Drop-oldest: what waited when the reader came back were the two newest frames.
  ASSERT_GE(responses.size(), 2u);
  EXPECT_EQ(responses[responses.size() - 2].sequence(), static_cast<uint64_t>(kFrames - 1));
  const server::ServerStats s = stats();
  EXPECT_EQ(s.frames_dropped, static_cast<int64_t>(dropped));
  EXPECT_EQ(s.frames_received, kFrames);
  // Bounded: at most queue_depth frames waited, at most two responses were held (one being
  // written, one ready); and the server did wait for the reader rather than buffer.
  EXPECT_LE(s.max_queued_frames_per_stream, 2);
  EXPECT_LE(s.max_buffered_responses_per_stream, 2);
  EXPECT_GT(s.write_waits, 0) << "the server's writes never waited for the slow reader";
}

TEST_F(ServerTest, SlowWatcherSkipsToTheLatestResult) {
  StartServer();
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 1024);
  arguments.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  auto channel =
      grpc::CreateCustomChannel(server_->address, grpc::InsecureChannelCredentials(), arguments);
  auto slow_stub = v1::Reacquisition::NewStub(channel);
  grpc::ClientContext watch_context;
  watch_context.set_deadline(
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(60000 * testing::DeadlineScale())));
  v1::WatchRequest watch_request;
  watch_request.set_camera_id("w");
  auto watch = slow_stub->Watch(&watch_context, watch_request);
  ASSERT_TRUE(testing::WaitFor([&] { return stats().active_watch_streams == 1; }));

  // Frames whose JPEGs (noise) are larger than the watcher's flow-control window.
  constexpr int kFrames = 12;
  auto context = ContextWithDeadline();
  auto stream = stub().Detect(context.get());
  uint64_t last_frame_id = 0;
  for (int i = 1; i <= kFrames; ++i) {
    v1::DetectResponse response;
    ASSERT_TRUE(RoundTrip(stream.get(),
                          DetectRequestFor(NoisePng(320, 240, static_cast<uint64_t>(i)),
                                           static_cast<uint64_t>(i), "w"),
                          &response));
    last_frame_id = response.frame_id();
  }
  stream->WritesDone();
  ASSERT_TRUE(stream->Finish().ok());

  uint64_t received = 0, skipped = 0;
  v1::WatchResponse seen;
  while (received + skipped < static_cast<uint64_t>(kFrames) && watch->Read(&seen)) {
    ++received;
    skipped += seen.results_skipped();
    EXPECT_FALSE(seen.jpeg().empty());
  }
  EXPECT_EQ(received + skipped, static_cast<uint64_t>(kFrames));
  EXPECT_GT(skipped, 0u);
  EXPECT_EQ(seen.result().frame_id(), last_frame_id);  // the latest always arrives
  watch_context.TryCancel();
  watch->Finish();
}

TEST_F(ServerTest, DeadlineEndsTheStreamAndFreesItsSlot) {
  StartServer();
  TeachBox();
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(1000));
  auto stream = stub().Detect(&context);
  // Frames keep the server busy when the deadline passes; the client never half-closes.
  for (int i = 1; i <= 3; ++i)
    stream->Write(DetectRequestFor(ScenePng(), static_cast<uint64_t>(i)));
  v1::DetectResponse response;
  while (stream->Read(&response)) {
  }
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_TRUE(testing::WaitFor([&] { return stats().active_detect_streams == 0; }));
  // And the server still answers.
  v1::ListObjectsResponse list;
  auto c = ContextWithDeadline();
  EXPECT_TRUE(stub().ListObjects(c.get(), {}, &list).ok());
}

TEST_F(ServerTest, CancelledStreamIsCleanedUpMidFrame) {
  StartServer();
  TeachBox();
  grpc::ClientContext context;
  auto stream = stub().Detect(&context);
  for (int i = 1; i <= 3; ++i)
    stream->Write(DetectRequestFor(ScenePng(), static_cast<uint64_t>(i)));
  ASSERT_TRUE(testing::WaitFor([&] { return stats().frames_received >= 1; }));
  context.TryCancel();
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  EXPECT_TRUE(testing::WaitFor([&] { return stats().active_detect_streams == 0; }));
  // And the server still answers.
  v1::ListObjectsResponse list;
  auto c = ContextWithDeadline();
  EXPECT_TRUE(stub().ListObjects(c.get(), {}, &list).ok());
}

// ---- frame references, augmentation, Watch ------------------------------------------------------

TEST_F(ServerTest, TeachOnAFrameTheServerProcessedByReference) {
  StartServer();
  auto context = ContextWithDeadline();
  auto stream = stub().Detect(context.get());
  v1::DetectRequest request = DetectRequestFor(ScenePng(), 7, "tablet");
  request.mutable_frame()->set_timestamp_ns(555);
  v1::DetectResponse response;
  ASSERT_TRUE(RoundTrip(stream.get(), request, &response));
  EXPECT_EQ(response.detections_size(), 0);  // nothing taught yet
  const uint64_t frame_id = response.frame_id();
  stream->WritesDone();
  ASSERT_TRUE(stream->Finish().ok());

  auto teach_ref = [&](const std::string& name, const std::function<void(v1::FrameRef*)>& select) {
    v1::TeachRequest teach;
    teach.set_name(name);
    teach.mutable_frame_ref()->set_camera_id("tablet");
    select(teach.mutable_frame_ref());
    testing::SetGesture(SceneFrame().box_polygon, teach.mutable_gesture());
    v1::TeachResponse taught;
    const grpc::Status status = Teach(teach, &taught);
    EXPECT_TRUE(status.ok()) << name << ": " << status.error_message();
    if (status.ok()) {
      EXPECT_EQ(taught.object().views(0).camera_id(), "tablet");
      EXPECT_EQ(taught.object().views(0).timestamp_ns(), 555);
      EXPECT_EQ(taught.object().views(0).image_width(), 480);
    }
  };
  teach_ref("by id", [&](v1::FrameRef* r) { r->set_frame_id(frame_id); });
  teach_ref("by sequence", [](v1::FrameRef* r) { r->set_sequence(7); });
  teach_ref("by timestamp", [](v1::FrameRef* r) { r->set_timestamp_ns(555); });
  teach_ref("latest", [](v1::FrameRef*) {});

  v1::TeachRequest unknown;
  unknown.set_name("nope");
  unknown.mutable_frame_ref()->set_camera_id("tablet");
  unknown.mutable_frame_ref()->set_frame_id(frame_id + 100);
  testing::SetGesture(SceneFrame().box_polygon, unknown.mutable_gesture());
  ExpectStatus(
      Teach(unknown), grpc::StatusCode::NOT_FOUND,
      "camera 'tablet' has no recent frame with frame_id " + std::to_string(frame_id + 100));
}

// A grown view is committed off the engine's lock (core/store/write_behind.h): it reaches the
// store after the response that reports it, within the writer's next pass.
TEST_F(ServerTest, AugmentedViewReportedByDetectReachesTheStore) {
  server::ServerOptions options = testing::TestServerOptions();
  ASSERT_TRUE(SetOption(&options.engine, "min_frame_gap", "1").ok());
  StartServer(options);
  TeachBox();
  auto context = ContextWithDeadline();
  auto stream = stub().Detect(context.get());
  int views_added = 0;
  // At 0.6 scale the change to the teach view is 1.67 >= h_min.
  for (int i = 1; i <= 3 && views_added == 0; ++i) {
    const testing::SyntheticFrame frame = WarpedBox(0.6, 5.0 * i, 240, 180, 480, 360, 20 + i);
    v1::DetectResponse response;
    ASSERT_TRUE(RoundTrip(
        stream.get(), DetectRequestFor(testing::EncodePng(frame.image), static_cast<uint64_t>(i)),
        &response));
    ASSERT_EQ(response.detections_size(), 1);
    for (const v1::ViewAdded& added : response.views_added()) {
      ++views_added;
      EXPECT_EQ(added.object_id(), 1);
      EXPECT_EQ(added.name(), "box");
      EXPECT_TRUE(testing::WaitFor(
          [&] { return store_.HasView(added.object_id(), added.view_id()); }, 10.0))
          << "view " << added.view_id() << " reported, never stored";
      EXPECT_NEAR(added.scale_to_teach(), 0.6, 0.05);
    }
  }
  stream->WritesDone();
  ASSERT_TRUE(stream->Finish().ok());
  ASSERT_GE(views_added, 1);
  v1::GetObjectRequest get;
  get.set_id(1);
  v1::ObjectInfo info;
  auto c = ContextWithDeadline();
  ASSERT_TRUE(stub().GetObject(c.get(), get, &info).ok());
  ASSERT_EQ(info.num_views(), 1 + views_added);
  EXPECT_FALSE(info.views(1).from_user());
}

TEST_F(ServerTest, WatchGetsTheLatestProcessedFrameOfItsCamera) {
  StartServer();
  TeachBox();
  grpc::ClientContext watch_context;
  watch_context.set_deadline(
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(30000 * testing::DeadlineScale())));
  v1::WatchRequest watch_request;
  watch_request.set_camera_id("arm");
  auto watch = stub().Watch(&watch_context, watch_request);
  grpc::ClientContext results_only_context;
  results_only_context.set_deadline(
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(30000 * testing::DeadlineScale())));
  watch_request.set_omit_image(true);
  auto results_only = stub().Watch(&results_only_context, watch_request);
  ASSERT_TRUE(testing::WaitFor([&] { return stats().active_watch_streams == 2; }));

  auto context = ContextWithDeadline();
  auto stream = stub().Detect(context.get());
  v1::DetectResponse detected;
  ASSERT_TRUE(RoundTrip(stream.get(), DetectRequestFor(ScenePng(), 3, "other-camera"), &detected));
  ASSERT_TRUE(RoundTrip(stream.get(), DetectRequestFor(ScenePng(), 4, "arm"), &detected));
  stream->WritesDone();
  ASSERT_TRUE(stream->Finish().ok());

  v1::WatchResponse seen;
  ASSERT_TRUE(watch->Read(&seen));
  EXPECT_EQ(seen.result().frame_id(), detected.frame_id());  // not the other camera's frame
  EXPECT_EQ(seen.result().camera_id(), "arm");
  ASSERT_EQ(seen.result().detections_size(), 1);
  EXPECT_EQ(seen.result().detections(0).name(), "box");
  const cv::Mat jpeg = cv::imdecode(cv::Mat(1, static_cast<int>(seen.jpeg().size()), CV_8U,
                                            const_cast<char*>(seen.jpeg().data())),
                                    cv::IMREAD_COLOR);
  EXPECT_EQ(jpeg.cols, 480);
  EXPECT_EQ(jpeg.rows, 360);
  v1::WatchResponse slim;
  ASSERT_TRUE(results_only->Read(&slim));
  EXPECT_EQ(slim.result().frame_id(), detected.frame_id());
  EXPECT_TRUE(slim.jpeg().empty());

  // The frame a watcher was shown can be taught by its id.
  v1::TeachRequest teach;
  teach.set_name("box again");
  teach.mutable_frame_ref()->set_camera_id("arm");
  teach.mutable_frame_ref()->set_frame_id(seen.result().frame_id());
  testing::SetGesture(SceneFrame().box_polygon, teach.mutable_gesture());
  EXPECT_TRUE(Teach(teach).ok());

  watch_context.TryCancel();
  results_only_context.TryCancel();
  EXPECT_EQ(watch->Finish().error_code(), grpc::StatusCode::CANCELLED);
  results_only->Finish();
  EXPECT_TRUE(testing::WaitFor([&] { return stats().active_watch_streams == 0; }));
}

TEST_F(ServerTest, WatchStreamsOverTheLimitAndAtShutdown) {
  server::ServerOptions options = testing::TestServerOptions();
  options.limits.max_watch_streams = 1;
  StartServer(options);
  grpc::ClientContext first_context;
  auto first = stub().Watch(&first_context, v1::WatchRequest());
  ASSERT_TRUE(testing::WaitFor([&] { return stats().active_watch_streams == 1; }));
  grpc::ClientContext second_context;
  auto second = stub().Watch(&second_context, v1::WatchRequest());
  v1::WatchResponse r;
  EXPECT_FALSE(second->Read(&r));
  ExpectStatus(second->Finish(), grpc::StatusCode::RESOURCE_EXHAUSTED,
               "too many concurrent Watch streams");
  // Shutdown ends the open watcher promptly with UNAVAILABLE.
  std::thread stopper([&] { server_->server->Shutdown(); });
  EXPECT_FALSE(first->Read(&r));
  EXPECT_EQ(first->Finish().error_code(), grpc::StatusCode::UNAVAILABLE);
  stopper.join();
}

// ---- health, reflection, info, persistence
// -------------------------------------------------------

TEST_F(ServerTest, HealthAndReflectionWorkWithoutAProtoFile) {
  StartServer();
  auto health = grpc::health::v1::Health::NewStub(server_->channel);
  for (const char* service : {"", "reacq.v1.Reacquisition"}) {
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(service);
    grpc::health::v1::HealthCheckResponse response;
    auto context = ContextWithDeadline();
    ASSERT_TRUE(health->Check(context.get(), request, &response).ok()) << service;
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  }
  // ServerReflectionRequest { list_services = "*" } (field 7).
  const std::string services =
      testing::ReflectionCall(server_->channel, std::string("\x3a\x01*", 3));
  EXPECT_THAT(services, HasSubstr("reacq.v1.Reacquisition"));
  EXPECT_THAT(services, HasSubstr("grpc.health.v1.Health"));
  // ServerReflectionRequest { file_containing_symbol = "reacq.v1.Reacquisition" } (field 4).
  const std::string symbol = "reacq.v1.Reacquisition";
  const std::string file = testing::ReflectionCall(
      server_->channel, std::string("\x22") + static_cast<char>(symbol.size()) + symbol);
  EXPECT_THAT(file, HasSubstr("reacq/v1/reacq.proto"));
  EXPECT_THAT(file, HasSubstr("QueryByName"));
}

TEST_F(ServerTest, ServerInfoReportsVersionParametersLimitsAndCounts) {
  server::ServerOptions options = testing::TestServerOptions();
  options.limits.queue_depth = 3;
  options.store_description = "sqlite:/somewhere/objects.db";
  ASSERT_TRUE(SetOption(&options.engine, "s_min", "0.85").ok());
  StartServer(options);
  const v1::TeachResponse taught = TeachBox();
  v1::ServerInfo info;
  auto context = ContextWithDeadline();
  ASSERT_TRUE(stub().GetServerInfo(context.get(), {}, &info).ok());
  EXPECT_EQ(info.version(), server::ServerVersion());
  EXPECT_EQ(info.api(), "reacq.v1");
  EXPECT_EQ(info.num_objects(), 1);
  EXPECT_EQ(info.num_views(), 1);
  EXPECT_EQ(info.store(), "sqlite:/somewhere/objects.db");
  EXPECT_EQ(info.limits().queue_depth(), 3);
  EXPECT_EQ(info.limits().max_image_width(), 4096);
  EXPECT_EQ(info.limits().workers(), 2);
  // The memory limits (issue 12) and the bound they give.
  EXPECT_EQ(info.limits().max_concurrent_teach(), 2);
  EXPECT_EQ(info.limits().max_queued_bytes(), 256 * 1024 * 1024);
  EXPECT_EQ(info.limits().frame_cache_bytes(), 256 * 1024 * 1024);
  EXPECT_EQ(info.limits().max_working_side_px(), 1600);
  EXPECT_EQ(info.limits().max_frame_keypoints(), 8000);
  EXPECT_EQ(info.limits().max_view_keypoints(), 4000);
  EXPECT_EQ(info.limits().memory_bound_bytes(),
            server::WorstCaseRssBytes(options.limits, options.engine, 2, taught.num_keypoints()));
  bool found = false;
  for (const v1::EngineParameter& p : info.engine_parameters()) {
    if (p.name() == "s_min") {
      found = true;
      EXPECT_EQ(p.value(), "0.85");
      for (const OptionInfo& o : DescribeOptions()) {
        if (o.name == "s_min") {
          EXPECT_EQ(p.default_value(), o.default_value);
        }
      }
      EXPECT_FALSE(p.description().empty());
    }
  }
  EXPECT_TRUE(found);
  EXPECT_EQ(info.engine_parameters_size(), static_cast<int>(DescribeOptions().size()));
}

TEST_F(ServerTest, RestartOnTheSameDatabaseReacquiresWithTheSameId) {
  testing::TempDir dir;
  const std::string path = dir.File("objects.db");
  int64_t id = 0;
  {
    auto store = SqliteObjectStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    StartServer(testing::TestServerOptions(), store->get());
    id = TeachBox("box").object().id();
    server_.reset();  // the server before the store it writes through
  }
  auto store = SqliteObjectStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  StartServer(testing::TestServerOptions(), store->get());
  EXPECT_EQ(server_->server->num_objects(), 1);
  auto context = ContextWithDeadline();
  auto stream = stub().Detect(context.get());
  v1::DetectResponse response;
  ASSERT_TRUE(RoundTrip(stream.get(), DetectRequestFor(ScenePng(), 1), &response));
  ASSERT_EQ(response.detections_size(), 1);
  EXPECT_EQ(response.detections(0).object_id(), id);
  EXPECT_EQ(response.detections(0).name(), "box");
  EXPECT_LT(MaxCornerError(FromProto(response.detections(0).polygon()), SceneFrame().box_polygon),
            4.0);
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  // A new object continues the id sequence.
  EXPECT_EQ(TeachBox("crate").object().id(), id + 1);
  server_.reset();
}

}  // namespace
}  // namespace reacq
