// Two real reacq-servers (the installed binary, separate processes) on one PostgreSQL database:
// what one is taught the other detects, renames and deletes reach the other, races on a name
// and on the view cap, kill -9 mid-teach, and a PostgreSQL outage while both stream frames.
// Skipped with a message only where PostgreSQL cannot be installed or started.
#include <fcntl.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "reacq/v1/reacq.grpc.pb.h"
#include "tests/pg/pg_test_util.h"
#include "tests/server/test_util.h"

namespace reacq {
namespace {

namespace fs = std::filesystem;
using testing::ContextWithDeadline;
using testing::DetectRequestFor;
using testing::EncodePng;
using testing::TeachRequestFor;
using testing::WarpedBox;
using Clock = std::chrono::steady_clock;
using DetectStream = grpc::ClientReaderWriter<v1::DetectRequest, v1::DetectResponse>;

const char* const kServer = REACQ_SERVER_BIN;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// One reacq-server process and a stub to it.
struct Server {
  std::string name;
  pid_t pid = -1;
  std::string address;
  std::string log;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::Reacquisition::Stub> stub;
  std::unique_ptr<grpc::health::v1::Health::Stub> health;

  // SERVING, NOT_SERVING, or "" when unreachable.
  std::string Health() const {
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    auto context = ContextWithDeadline(2.0);
    if (!health->Check(context.get(), request, &response).ok()) return "";
    return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
  }
  grpc::Status Teach(const std::string& image, const std::string& object_name,
                     v1::TeachResponse* response = nullptr) const {
    v1::TeachResponse r;
    auto context = ContextWithDeadline(30.0);
    return stub->Teach(context.get(), TeachRequestFor(image, testing::BoxGesture(), object_name),
                       response ? response : &r);
  }
  std::vector<v1::ObjectInfo> List() const {
    v1::ListObjectsRequest request;
    v1::ListObjectsResponse response;
    auto context = ContextWithDeadline(10.0);
    std::vector<v1::ObjectInfo> out;
    if (stub->ListObjects(context.get(), request, &response).ok()) {
      for (const auto& o : response.objects()) out.push_back(o);
    }
    return out;
  }
  grpc::Status Rename(int64_t id, const std::string& new_name) const {
    v1::RenameObjectRequest request;
    request.set_id(id);
    request.set_new_name(new_name);
    v1::ObjectInfo response;
    auto context = ContextWithDeadline(10.0);
    return stub->RenameObject(context.get(), request, &response);
  }
  grpc::Status Delete(int64_t id) const {
    v1::DeleteObjectRequest request;
    request.set_id(id);
    v1::DeleteObjectResponse response;
    auto context = ContextWithDeadline(10.0);
    return stub->DeleteObject(context.get(), request, &response);
  }
};

class Fleet : public ::testing::Test {
 public:
  void SetUp() override {
    ASSERT_TRUE(fs::exists(kServer)) << kServer << " is not built";
    if (db_.uri().empty()) GTEST_SKIP() << "PostgreSQL is not available: " << db_.skip_reason();
    box_ = testing::ReadFileBytes(testing::SamplePath("box.png"));
  }
  void TearDown() override {
    for (auto& s : servers_) {
      if (s->pid > 0) {
        kill(s->pid, SIGKILL);
        waitpid(s->pid, nullptr, 0);
      }
      if (HasFailure()) std::cout << "---- " << s->name << " log ----\n" << ReadFile(s->log);
    }
  }

  // Starts reacq-server on `uri` and a free port; waits until it listens (and, with `serving`,
  // until grpc.health.v1 says SERVING).
  Server* Start(const std::string& name, const std::vector<std::string>& extra = {},
                const std::string& uri = "", bool serving = true) {
    auto s = std::make_unique<Server>();
    s->name = name;
    s->log = dir_.File(name + ".log");
    const std::string port_file = dir_.File(name + ".port." + std::to_string(servers_.size()));
    std::vector<std::string> argv = {
        kServer,       "--listen", "127.0.0.1:0", "--db", uri.empty() ? db_.uri() : uri,
        "--port-file", port_file,  "--workers",   "1"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    const pid_t pid = fork();
    if (pid == 0) {
      const int fd = open(s->log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      std::vector<char*> args;
      for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      execv(args[0], args.data());
      _exit(127);
    }
    s->pid = pid;
    EXPECT_TRUE(testing::WaitFor([&] { return fs::exists(port_file); }, 30.0))
        << name << " wrote no port file: " << ReadFile(s->log);
    s->address = "127.0.0.1:" + ReadFile(port_file).substr(0, ReadFile(port_file).find('\n'));
    s->channel = grpc::CreateChannel(s->address, grpc::InsecureChannelCredentials());
    s->stub = v1::Reacquisition::NewStub(s->channel);
    s->health = grpc::health::v1::Health::NewStub(s->channel);
    if (serving) {
      EXPECT_TRUE(testing::WaitFor([&] { return s->Health() == "SERVING"; }, 30.0))
          << name << " never SERVING: " << ReadFile(s->log);
    }
    servers_.push_back(std::move(s));
    return servers_.back().get();
  }

  // A frame with the box in it, at `scale`.
  std::string Frame(double scale = 0.8, double angle = 10, uint64_t seed = 1) {
    return EncodePng(WarpedBox(scale, angle, 240, 180, 480, 360, seed).image);
  }

  testing::PgDatabase db_;
  testing::TempDir dir_;
  std::string box_;
  std::vector<std::unique_ptr<Server>> servers_;
};

TEST_F(Fleet, TaughtOnADetectedOnBWithinOneSecond) {
  Server* a = Start("A");
  Server* b = Start("B");
  const std::string frame = Frame();
  // B streams frames (nothing known yet: no detections).
  auto context = ContextWithDeadline(60.0);
  std::unique_ptr<DetectStream> stream = b->stub->Detect(context.get());
  v1::DetectResponse response;
  ASSERT_TRUE(stream->Write(DetectRequestFor(frame, 0)) && stream->Read(&response));
  EXPECT_EQ(response.detections_size(), 0);
  const auto frame_start = Clock::now();
  ASSERT_TRUE(stream->Write(DetectRequestFor(frame, 0)) && stream->Read(&response));
  const double frame_s = SecondsSince(frame_start);

  const auto t0 = Clock::now();
  v1::TeachResponse taught;
  ASSERT_TRUE(a->Teach(box_, "box", &taught).ok());
  const double teach_s = SecondsSince(t0);
  const auto t1 = Clock::now();  // the object is committed (Teach acknowledged)
  std::atomic<double> known_s{-1};
  std::thread poller([&] {  // when B's engine holds it (ListObjects), polled every 2 ms
    while (SecondsSince(t1) < 10.0 && b->List().empty()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    known_s = SecondsSince(t1);
  });
  double detected_s = -1;
  uint64_t sequence = 1;
  while (SecondsSince(t1) < 10.0 && detected_s < 0) {
    ASSERT_TRUE(stream->Write(DetectRequestFor(frame, ++sequence)) && stream->Read(&response));
    for (const auto& d : response.detections()) {
      if (d.object_id() == taught.object().id()) detected_s = SecondsSince(t1);
    }
  }
  poller.join();
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  std::printf(
      "fleet: Teach on A took %.0f ms; B knew the object %.0f ms after the Teach "
      "returned, detected it in a frame %.0f ms after (one frame takes B %.0f ms)\n",
      teach_s * 1000, known_s.load() * 1000, detected_s * 1000, frame_s * 1000);
  ASSERT_GE(detected_s, 0.0) << "B never detected the object taught on A";
  EXPECT_LT(detected_s, 1.0);
  // The detection carries the name and id A gave.
  auto objects = b->List();
  ASSERT_EQ(objects.size(), 1u);
  EXPECT_EQ(objects[0].name(), "box");
  EXPECT_EQ(objects[0].id(), taught.object().id());
}

TEST_F(Fleet, RenameAndDeleteOnBReachA) {
  Server* a = Start("A");
  Server* b = Start("B");
  v1::TeachResponse box, cup;
  ASSERT_TRUE(a->Teach(box_, "box", &box).ok());
  ASSERT_TRUE(b->Teach(box_, "cup", &cup).ok());
  EXPECT_NE(box.object().id(), cup.object().id());
  ASSERT_TRUE(testing::WaitFor([&] { return b->List().size() == 2 && a->List().size() == 2; }));
  ASSERT_TRUE(b->Rename(box.object().id(), "Tire Pallet").ok());
  ASSERT_TRUE(testing::WaitFor([&] {
    for (const auto& o : a->List()) {
      if (o.id() == box.object().id()) return o.name() == "Tire Pallet";
    }
    return false;
  }));
  // A now refuses the old name's new owner... and the new name, case-insensitively.
  EXPECT_EQ(a->Teach(box_, "tire pallet").error_code(), grpc::StatusCode::ALREADY_EXISTS);
  ASSERT_TRUE(b->Delete(cup.object().id()).ok());
  ASSERT_TRUE(testing::WaitFor([&] { return a->List().size() == 1; }));
  EXPECT_EQ(a->List()[0].name(), "Tire Pallet");
  // A detects the renamed object under its new name; the deleted one is gone from its index.
  auto context = ContextWithDeadline(30.0);
  auto stream = a->stub->Detect(context.get());
  v1::DetectResponse response;
  ASSERT_TRUE(stream->Write(DetectRequestFor(Frame(), 1)) && stream->Read(&response));
  ASSERT_EQ(response.detections_size(), 1);
  EXPECT_EQ(response.detections(0).name(), "Tire Pallet");
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM objects"), 1);
}

// A camera registered on A is known to B (the change log) and to a server started afterwards
// (loaded with the objects). Seen through what a calibration changes: the bearing in the world
// estimate of a detection made with a robot pose (an ideal camera gives none, heading = yaw).
TEST_F(Fleet, ACameraRegisteredOnAIsKnownToBAndToAServerStartedLater) {
  Server* a = Start("A");
  Server* b = Start("B");
  ASSERT_TRUE(a->Teach(box_, "box").ok());
  v1::RegisterCameraRequest camera;
  camera.set_camera_id("cam");
  camera.mutable_calibration()->set_fx(500);
  camera.mutable_calibration()->set_fy(500);
  camera.mutable_calibration()->set_cx(0);  // far left of the frame: a large bearing
  camera.mutable_calibration()->set_cy(0);
  v1::RegisterCameraResponse registered;
  {
    auto context = ContextWithDeadline(10.0);
    ASSERT_TRUE(a->stub->RegisterCamera(context.get(), camera, &registered).ok());
  }
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM cameras WHERE camera_id = 'cam' AND fx = 500"), 1);
  // The box is near the frame's centre (x ~ 240 px), so the bearing is about -atan(240 / 500).
  const auto heading_seen_by = [&](Server* s) -> double {
    auto context = ContextWithDeadline(30.0);
    auto stream = s->stub->Detect(context.get());
    v1::DetectRequest request = DetectRequestFor(Frame(), 1, "cam");
    request.mutable_frame()->mutable_robot_pose()->set_x_m(1.0);
    v1::DetectResponse response;
    if (!stream->Write(request) || !stream->Read(&response)) return 0.0;
    stream->WritesDone();
    stream->Finish();
    if (response.detections_size() != 1) return 0.0;
    for (const v1::ObjectInfo& o : s->List()) {
      if (o.has_world()) return o.world().heading_rad();
    }
    return 0.0;
  };
  double on_b = 0.0;
  ASSERT_TRUE(testing::WaitFor([&] { return std::abs(on_b = heading_seen_by(b)) > 0.2; }, 10.0))
      << "B detects without A's calibration (heading " << on_b << ")";
  EXPECT_NEAR(on_b, -std::atan(240.0 / 500.0), 0.15);
  Server* c = Start("C");
  const double on_c = heading_seen_by(c);
  EXPECT_NEAR(on_c, on_b, 0.05) << "a server started later did not load the calibration";
}

// What stays per server in a fleet is refused clearly on the others: Watch of a camera that
// streams to A is FAILED_PRECONDITION on B at once (it would otherwise wait forever), and works
// on A; a Teach by frame_ref of A's frame, sent to B, is NOT_FOUND saying where frames are.
TEST_F(Fleet, WatchAndFrameRefOfACameraStreamingToAreRefusedClearlyOnB) {
  Server* a = Start("A");
  Server* b = Start("B");
  ASSERT_TRUE(a->Teach(box_, "box").ok());
  auto stream_context = ContextWithDeadline(60.0);
  auto stream = a->stub->Detect(stream_context.get());
  v1::DetectResponse response;
  ASSERT_TRUE(stream->Write(DetectRequestFor(Frame(), 1, "cam")) && stream->Read(&response));

  v1::WatchRequest watch;
  watch.set_camera_id("cam");
  watch.set_omit_image(true);
  {
    auto context = ContextWithDeadline(10.0);
    auto reader = b->stub->Watch(context.get(), watch);
    v1::WatchResponse got;
    const auto t0 = std::chrono::steady_clock::now();
    EXPECT_FALSE(reader->Read(&got));
    const grpc::Status s = reader->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << s.error_message();
    EXPECT_THAT(s.error_message(), ::testing::HasSubstr("Detect stream"));
    EXPECT_LT(SecondsSince(t0), 2.0);
  }
  {
    // On A, the camera's next frame reaches the watcher.
    auto context = ContextWithDeadline(20.0);
    auto reader = a->stub->Watch(context.get(), watch);
    std::thread more([&] {
      for (uint64_t seq = 2; seq < 6; ++seq) {
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
        v1::DetectResponse r;
        if (!stream->Write(DetectRequestFor(Frame(), seq, "cam")) || !stream->Read(&r)) break;
      }
    });
    v1::WatchResponse got;
    EXPECT_TRUE(reader->Read(&got));
    EXPECT_EQ(got.result().camera_id(), "cam");
    context->TryCancel();
    reader->Finish();
    more.join();
  }
  stream->WritesDone();
  stream->Finish();
  v1::TeachRequest by_ref;
  by_ref.mutable_frame_ref()->set_camera_id("cam");
  by_ref.mutable_frame_ref()->set_frame_id(response.frame_id());
  by_ref.set_name("cup");
  testing::SetGesture(testing::BoxGesture(), by_ref.mutable_gesture());
  v1::TeachResponse taught;
  auto context = ContextWithDeadline(10.0);
  const grpc::Status s = b->stub->Teach(context.get(), by_ref, &taught);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << s.error_message();
  EXPECT_THAT(s.error_message(), ::testing::HasSubstr("server the camera streams to"));
}

TEST_F(Fleet, ConcurrentTeachOfOneNameOnAAndBGivesExactlyOneObject) {
  Server* a = Start("A");
  Server* b = Start("B");
  for (int round = 0; round < 3; ++round) {
    const std::string name = "pallet " + std::to_string(round);
    grpc::Status sa, sb;
    std::thread ta([&] { sa = a->Teach(box_, name); });
    std::thread tb([&] { sb = b->Teach(box_, "PALLET " + std::to_string(round)); });
    ta.join();
    tb.join();
    EXPECT_EQ(static_cast<int>(sa.ok()) + static_cast<int>(sb.ok()), 1)
        << name << ": A " << sa.error_message() << " / B " << sb.error_message();
    const grpc::Status& loser = sa.ok() ? sb : sa;
    EXPECT_EQ(loser.error_code(), grpc::StatusCode::ALREADY_EXISTS) << loser.error_message();
  }
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM objects"), 3);
  ASSERT_TRUE(testing::WaitFor([&] { return a->List().size() == 3 && b->List().size() == 3; }));
}

TEST_F(Fleet, ConcurrentAugmentationFromBothNeverExceedsMaxViews) {
  const std::vector<std::string> flags = {"--set", "max_views=2", "--set", "min_frame_gap=1"};
  Server* a = Start("A", flags);
  Server* b = Start("B", flags);
  v1::TeachResponse taught;
  ASSERT_TRUE(a->Teach(box_, "box", &taught).ok());
  ASSERT_TRUE(testing::WaitFor([&] { return b->List().size() == 1; }));
  // Scales far enough apart (h_min 1.2) that each could be a new view; both servers see them.
  const std::vector<double> scales = {0.6, 0.45, 1.5, 0.7, 0.5, 1.3, 0.4, 0.65};
  std::vector<std::string> frames;
  for (size_t i = 0; i < scales.size(); ++i) {
    frames.push_back(Frame(scales[i], 5.0 * static_cast<double>(i), 30 + i));
  }
  std::atomic<int> added{0}, max_views_seen{0};
  auto stream_all = [&](Server* s, bool reverse) {
    auto context = ContextWithDeadline(120.0);
    auto stream = s->stub->Detect(context.get());
    for (size_t k = 0; k < frames.size(); ++k) {
      const size_t i = reverse ? frames.size() - 1 - k : k;
      v1::DetectResponse response;
      if (!stream->Write(DetectRequestFor(frames[i], k + 1)) || !stream->Read(&response)) break;
      added += response.views_added_size();
    }
    stream->WritesDone();
    EXPECT_TRUE(stream->Finish().ok());
  };
  std::atomic<bool> done{false};
  std::thread watcher([&] {
    while (!done) {
      const int n = static_cast<int>(db_.QueryInt("SELECT count(*) FROM views"));
      if (n > max_views_seen) max_views_seen = n;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  });
  std::thread ta([&] { stream_all(a, false); });
  std::thread tb([&] { stream_all(b, true); });
  ta.join();
  tb.join();
  done = true;
  watcher.join();
  std::printf(
      "fleet: %d views added by augmentation on A and B together; most views stored at "
      "once: %d (max_views 2)\n",
      added.load(), max_views_seen.load());
  EXPECT_GE(added.load(), 1) << "augmentation never filled the model: the case shows nothing";
  EXPECT_EQ(max_views_seen.load(), 2);
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM views"), 2);
  // Both servers converge on what is stored.
  const int64_t stored = db_.QueryInt("SELECT count(*) FROM views");
  ASSERT_TRUE(testing::WaitFor([&] {
    auto la = a->List(), lb = b->List();
    return la.size() == 1 && lb.size() == 1 && la[0].num_views() == stored &&
           lb[0].num_views() == stored;
  })) << "A "
      << a->List()[0].num_views() << " B " << b->List()[0].num_views() << " stored " << stored;
  // Grown views are queued (core/store/write_behind.h): those that lost the database's race
  // were taken back by reloading the object as stored. How often, for the record.
  const auto count = [](const std::string& text, const std::string& what) {
    int n = 0;
    for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
    return n;
  };
  std::printf("fleet: queued views the database refused, their object reloaded: A %d, B %d\n",
              count(ReadFile(a->log), "reloaded as stored"),
              count(ReadFile(b->log), "reloaded as stored"));
}

TEST_F(Fleet, KillMinus9OfAMidTeachLeavesBServingAndTheDatabaseConsistent) {
  Server* a = Start("A");
  Server* b = Start("B");
  ASSERT_TRUE(a->Teach(box_, "first").ok());
  // Teach calls on A in a loop; A is killed while they run.
  std::atomic<int> acknowledged{0};
  std::thread teacher([&] {
    for (int i = 0; i < 50; ++i) {
      if (!a->Teach(box_, "object " + std::to_string(i)).ok()) return;
      ++acknowledged;
    }
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  kill(a->pid, SIGKILL);
  waitpid(a->pid, nullptr, 0);
  a->pid = -1;
  teacher.join();
  // Every acknowledged Teach is stored; no object without views; B holds what is stored.
  const int64_t stored = db_.QueryInt("SELECT count(*) FROM objects");
  EXPECT_GE(stored, 1 + acknowledged.load());
  EXPECT_LE(stored, 2 + acknowledged.load());  // at most one committed but not acknowledged
  EXPECT_EQ(db_.QueryInt("SELECT count(*) FROM objects o WHERE NOT EXISTS (SELECT 1 FROM views v "
                         "WHERE v.object_id = o.id)"),
            0);
  EXPECT_EQ(b->Health(), "SERVING");
  ASSERT_TRUE(testing::WaitFor([&] { return static_cast<int64_t>(b->List().size()) == stored; }));
  // B serves: detects and teaches.
  auto context = ContextWithDeadline(30.0);
  auto stream = b->stub->Detect(context.get());
  v1::DetectResponse response;
  ASSERT_TRUE(stream->Write(DetectRequestFor(Frame(), 1)) && stream->Read(&response));
  EXPECT_GE(response.detections_size(), 1);
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_TRUE(b->Teach(box_, "after the crash").ok());
  // A restarted loads the same database.
  Server* again = Start("A2");
  EXPECT_EQ(static_cast<int64_t>(again->List().size()), stored + 1);
  std::printf("fleet: A killed after %d acknowledged Teach calls; %lld objects stored\n",
              acknowledged.load(), static_cast<long long>(stored));
}

// A cluster of its own: halting it must not disturb the other cases.
TEST(FleetOutage, PostgresRestartWhileBothStream) {
  ASSERT_TRUE(fs::exists(kServer)) << kServer << " is not built";
  std::string why;
  if (testing::PgAdminUri(&why).empty()) GTEST_SKIP() << "PostgreSQL is not available: " << why;
  // Not under a TempDir (mode 0700, root's): the postgres user must reach the directory.
  std::string cluster = (fs::temp_directory_path() / "reacq-pg-outage-XXXXXX").string();
  ASSERT_NE(mkdtemp(cluster.data()), nullptr);
  const std::string script = testing::PgScript();
  ASSERT_EQ(std::system(("bash '" + script + "' start '" + cluster + "' >&2").c_str()), 0);
  struct Stop {
    std::string cmd;
    ~Stop() {
      if (std::system(cmd.c_str()) != 0) std::fprintf(stderr, "cluster stop failed\n");
    }
  } stop{"bash '" + script + "' stop '" + cluster + "' >/dev/null 2>&1"};
  std::string uri = ReadFile(cluster + "/env");
  uri = uri.substr(uri.find("REACQ_TEST_PG_URI=") + 18);
  uri = uri.substr(0, uri.find('\n'));

  // The fixture's helpers, on this cluster.
  struct Local : Fleet {
    void TestBody() override {}
    ~Local() override { TearDown(); }
  } fleet;
  fleet.box_ = testing::ReadFileBytes(testing::SamplePath("box.png"));
  Server* a = fleet.Start("A", {}, uri);
  Server* b = fleet.Start("B", {}, uri);
  ASSERT_TRUE(a->Teach(fleet.box_, "box").ok());
  ASSERT_TRUE(testing::WaitFor([&] { return b->List().size() == 1; }));

  // Both stream frames all along.
  std::atomic<bool> streaming{true};
  std::atomic<int> detections_during_outage{0}, frames_during_outage{0};
  std::atomic<bool> outage{false};
  const std::string frame = fleet.Frame();
  auto streamer = [&](Server* s) {
    auto context = ContextWithDeadline(120.0);
    auto stream = s->stub->Detect(context.get());
    uint64_t n = 0;
    while (streaming) {
      v1::DetectResponse response;
      if (!stream->Write(DetectRequestFor(frame, ++n)) || !stream->Read(&response)) {
        ADD_FAILURE() << s->name << ": the Detect stream broke";
        return;
      }
      if (outage) {
        ++frames_during_outage;
        if (response.detections_size() > 0) ++detections_during_outage;
      }
    }
    stream->WritesDone();
    EXPECT_TRUE(stream->Finish().ok());
  };
  std::thread ta(streamer, a), tb(streamer, b);

  ASSERT_EQ(std::system(("bash '" + script + "' halt '" + cluster + "'").c_str()), 0);
  outage = true;
  // A server started now waits for the database, saying NOT_SERVING.
  Server* c = fleet.Start("C", {}, uri, /*serving=*/false);
  EXPECT_TRUE(testing::WaitFor([&] { return c->Health() == "NOT_SERVING"; }, 10.0));
  // Mutations fail with UNAVAILABLE and a message; detection goes on.
  grpc::Status teach = a->Teach(fleet.box_, "during the outage");
  EXPECT_EQ(teach.error_code(), grpc::StatusCode::UNAVAILABLE) << teach.error_message();
  EXPECT_THAT(teach.error_message(), ::testing::HasSubstr("PostgreSQL"));
  grpc::Status rename = b->Rename(1, "renamed during the outage");
  EXPECT_EQ(rename.error_code(), grpc::StatusCode::UNAVAILABLE) << rename.error_message();
  EXPECT_TRUE(testing::WaitFor([&] { return detections_during_outage.load() >= 4; }, 20.0));
  EXPECT_EQ(a->Health(), "SERVING");  // detection is served from memory

  const auto resumed = Clock::now();
  ASSERT_EQ(std::system(("bash '" + script + "' resume '" + cluster + "'").c_str()), 0);
  outage = false;
  // Both take changes again, and what one does after the outage reaches the other.
  double writable_s = -1;
  ASSERT_TRUE(testing::WaitFor(
      [&] {
        if (!a->Teach(fleet.box_, "after the outage").ok()) return false;
        writable_s = SecondsSince(resumed);
        return true;
      },
      30.0));
  ASSERT_TRUE(testing::WaitFor([&] { return b->Rename(1, "box again").ok(); }, 30.0));
  ASSERT_TRUE(testing::WaitFor([&] {
    auto la = a->List();
    auto lb = b->List();
    return la.size() == 2 && lb.size() == 2 && la[0].name() == "box again";
  }));
  // C loaded once the database was back.
  EXPECT_TRUE(testing::WaitFor([&] { return c->Health() == "SERVING"; }, 30.0));
  EXPECT_TRUE(testing::WaitFor([&] { return c->List().size() == 2; }, 10.0));
  streaming = false;
  ta.join();
  tb.join();
  std::printf(
      "fleet outage: %d frames processed during the outage, %d with a detection; "
      "changes accepted again %.1f s after PostgreSQL was back\n",
      frames_during_outage.load(), detections_during_outage.load(), writable_s);
}

}  // namespace
}  // namespace reacq
