// The paper's guided tour, end to end with the real binaries on real frames (ctest label e2e):
//  1. the tour: a person shows the robot objects in two places, taught with reacqctl from one
//     frame each: the old man and the chicken painted on the graffiti wall (two disjoint regions
//     of oxford_graf frame 1, camera "hall") and the liquor bottle (otb_liquor frame 1, its
//     teach.txt gesture, camera "shelf");
//  2. the reacquisition: two reacq-stream processes at once, one per camera, on later frames
//     (graf views 2-3; liquor frames 11, 21, ... 201, the paper's 2-3 Hz protocol), with
//     --annotate; the detections are checked against the ground truth;
//  3. the commands: reacq-plan by name, in other words than the names ("where is the chicken?",
//     "pick up the bottle of liquor", ...), which must ground to the right objects and report
//     where they were last seen (camera, time and polygon of the last detection); ambiguous and
//     unknown expressions; "it" across commands on stdin; --wait on a live stream.
// Skips with a message when the shared data is absent.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/geometry/polygon.h"

namespace reacq {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const std::string kBin = REACQ_BINARY_DIR;
const std::string kData = REACQ_DATA_DIR;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Starts argv[0] with stdout and stderr to files; stdin from `stdin_path` ("" = /dev/null).
pid_t Spawn(const std::vector<std::string>& argv, const std::string& out_path,
            const std::string& err_path, const std::string& stdin_path = "", int timeout_s = 600) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int in = open(stdin_path.empty() ? "/dev/null" : stdin_path.c_str(), O_RDONLY);
    const int out = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(in, 0);
    dup2(out, 1);
    dup2(err, 2);
    alarm(static_cast<unsigned>(timeout_s));  // survives exec: a hung program is killed
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  return pid;
}

int Wait(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}

void Stop(pid_t pid) {
  kill(pid, SIGTERM);
  for (int i = 0; i < 100; ++i) {
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
}

struct Result {
  int exit_code = -1;
  std::string out, err;
};

class GuidedTour : public ::testing::Test {
 protected:
  void SetUp() override {
    graf_ = kData + "/sequences/oxford_graf";
    liquor_ = kData + "/sequences/otb_liquor";
    if (!fs::exists(graf_ + "/frames/000001.jpg") || !fs::exists(liquor_ + "/frames/000201.jpg")) {
      GTEST_SKIP() << "the shared data (" << graf_ << ", " << liquor_
                   << ") is absent: the guided tour needs real frames";
    }
    for (const char* bin : {"server/reacq-server", "client/cli/reacqctl",
                            "client/stream/reacq-stream", "client/planner/reacq-plan"}) {
      ASSERT_TRUE(fs::exists(kBin + "/" + bin)) << kBin << "/" << bin << " is not built";
    }
    char tmpl[] = "/tmp/reacq-tour.XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    tmp_ = tmpl;
    server_pid_ = Spawn({kBin + "/server/reacq-server", "--listen", "127.0.0.1:0", "--port-file",
                         tmp_ + "/port", "--db", tmp_ + "/objects.db"},
                        tmp_ + "/server.out", tmp_ + "/server.log");
    for (int i = 0; i < 300 && ReadFile(tmp_ + "/port").empty(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    const std::string port = ReadFile(tmp_ + "/port");
    ASSERT_FALSE(port.empty()) << "reacq-server did not start:\n" << ReadFile(tmp_ + "/server.log");
    server_ = "127.0.0.1:" + port.substr(0, port.find_first_of("\r\n"));
  }

  void TearDown() override {
    if (server_pid_ > 0) Stop(server_pid_);
    if (HasFailure() && !tmp_.empty()) {
      std::cout << "server log:\n" << ReadFile(tmp_ + "/server.log") << "\n(kept " << tmp_ << ")\n";
    } else if (!tmp_.empty()) {
      fs::remove_all(tmp_);
    }
  }

  Result Run(const std::string& name, const std::vector<std::string>& argv,
             const std::string& stdin_text = "") {
    std::string in_path;
    if (!stdin_text.empty()) {
      in_path = tmp_ + "/" + name + ".in";
      std::ofstream(in_path) << stdin_text;
    }
    const std::string out = tmp_ + "/" + name + ".out", err = tmp_ + "/" + name + ".err";
    Result r;
    r.exit_code = Wait(Spawn(argv, out, err, in_path));
    r.out = ReadFile(out);
    r.err = ReadFile(err);
    return r;
  }

  json Plan(const std::vector<std::string>& extra, const std::string& command, int want_exit) {
    std::vector<std::string> argv = {kBin + "/client/planner/reacq-plan", "--server", server_,
                                     "--json"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    argv.push_back(command);
    const Result r = Run("plan", argv);
    EXPECT_EQ(r.exit_code, want_exit) << command << "\n" << r.out << r.err;
    try {
      return json::parse(r.out);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "reacq-plan \"" << command << "\" printed no JSON: " << r.out << r.err;
      return json::object();
    }
  }

  std::string graf_, liquor_, tmp_, server_;
  pid_t server_pid_ = -1;
};

Polygon ToPolygon(const json& points) {
  Polygon p;
  for (const auto& xy : points) p.emplace_back(xy[0].get<double>(), xy[1].get<double>());
  return p;
}

std::string PolygonArg(const Polygon& p) {
  std::ostringstream s;
  for (const auto& v : p) s << v.x << "," << v.y << " ";
  return s.str();
}

// Ground truth of oxford_graf frame `n`: the homography from frame 1, from the published
// mapping of the central rectangle (groundtruth_polygon.txt).
cv::Mat GrafFrameFromFirst(const std::string& graf, int n) {
  std::ifstream in(graf + "/groundtruth_polygon.txt");
  std::string line;
  for (int i = 0; i < n && std::getline(in, line); ++i) {
  }
  std::istringstream s(line);
  std::vector<cv::Point2f> quad(4);
  for (auto& p : quad) s >> p.x >> p.y;
  const std::vector<cv::Point2f> rect = {{200, 160}, {600, 160}, {600, 480}, {200, 480}};
  return cv::getPerspectiveTransform(rect, quad);
}

Polygon Map(const cv::Mat& h, const Polygon& p) {
  std::vector<cv::Point2d> out;
  cv::perspectiveTransform(p, out, h);
  return out;
}

cv::Rect2d LiquorTruth(const std::string& liquor, int n) {
  std::ifstream in(liquor + "/groundtruth.txt");
  std::string line;
  for (int i = 0; i < n && std::getline(in, line); ++i) {
  }
  for (char& c : line) {
    if (c == ',') c = ' ';
  }
  std::istringstream s(line);
  cv::Rect2d r;
  s >> r.x >> r.y >> r.width >> r.height;
  return r;
}

struct Sighting {
  std::string camera;
  int frame = 0;
  int64_t time_ns = 0;
  Polygon polygon;
};

TEST_F(GuidedTour, TeachStreamAndCommandByName) {
  // ---- 1. the tour ------------------------------------------------------------------------
  const Polygon old_man = {{190, 110}, {450, 110}, {450, 470}, {190, 470}};
  const Polygon chicken = {{465, 150}, {690, 150}, {690, 480}, {465, 480}};
  Polygon bottle;
  {
    std::istringstream teach(ReadFile(liquor_ + "/teach.txt"));
    int frame = 0;
    teach >> frame;
    ASSERT_EQ(frame, 1);
    double x, y;
    while (teach >> x >> y) bottle.emplace_back(x, y);
    ASSERT_GE(bottle.size(), 3u);
  }
  struct Taught {
    std::string name, camera, image;
    Polygon gesture;
  };
  const std::vector<Taught> tour = {
      {"old man graffiti", "hall", graf_ + "/frames/000001.jpg", old_man},
      {"chicken graffiti", "hall", graf_ + "/frames/000001.jpg", chicken},
      {"liquor bottle", "shelf", liquor_ + "/frames/000001.jpg", bottle},
  };
  std::map<std::string, int64_t> ids;
  for (const Taught& t : tour) {
    const Result r = Run("teach", {kBin + "/client/cli/reacqctl", "--server", server_, "--json",
                                   "teach", "--image", t.image, "--polygon", PolygonArg(t.gesture),
                                   "--name", t.name, "--camera", t.camera});
    ASSERT_EQ(r.exit_code, 0) << "teach " << t.name << ": " << r.out << r.err;
    const json j = json::parse(r.out);
    ids[t.name] = j.at("id").get<int64_t>();
    std::cout << "tour: taught \"" << t.name << "\" (object " << ids[t.name] << ") on camera "
              << t.camera << "\n";
  }

  // ---- 2. the reacquisition: two cameras streaming at once ----------------------------------
  const std::string stream = kBin + "/client/stream/reacq-stream";
  const pid_t hall =
      Spawn({stream, "--server", server_, "--camera-id", "hall", "--json", "--start", "2",
             "--max-frames", "2", "--annotate", tmp_ + "/annotated-hall", graf_ + "/frames"},
            tmp_ + "/hall.jsonl", tmp_ + "/hall.err");
  const pid_t shelf = Spawn(
      {stream, "--server", server_, "--camera-id", "shelf", "--json", "--start", "11", "--step",
       "10", "--max-frames", "20", "--annotate", tmp_ + "/shelf.mp4", liquor_ + "/frames"},
      tmp_ + "/shelf.jsonl", tmp_ + "/shelf.err");
  ASSERT_EQ(Wait(hall), 0) << ReadFile(tmp_ + "/hall.err");
  ASSERT_EQ(Wait(shelf), 0) << ReadFile(tmp_ + "/shelf.err");

  std::map<std::string, std::vector<Sighting>> seen;  // by object name, in stream order
  int hall_frames = 0, shelf_frames = 0;
  for (const auto& [camera, file] :
       {std::pair<std::string, std::string>{"hall", "/hall.jsonl"}, {"shelf", "/shelf.jsonl"}}) {
    std::istringstream lines(ReadFile(tmp_ + file));
    std::string line;
    while (std::getline(lines, line)) {
      const json r = json::parse(line);
      EXPECT_EQ(r.at("camera_id"), camera);
      (camera == "hall" ? hall_frames : shelf_frames)++;
      for (const auto& d : r.at("detections")) {
        seen[d.at("name")].push_back({camera, r.at("source_frame").get<int>(),
                                      r.at("timestamp_ns").get<int64_t>(),
                                      ToPolygon(d.at("polygon"))});
      }
    }
  }
  EXPECT_EQ(hall_frames, 2);
  EXPECT_EQ(shelf_frames, 20);
  EXPECT_TRUE(fs::exists(tmp_ + "/annotated-hall/000002.jpg"));
  EXPECT_TRUE(fs::exists(tmp_ + "/annotated-hall/000003.jpg"));
  EXPECT_GT(fs::exists(tmp_ + "/shelf.mp4") ? fs::file_size(tmp_ + "/shelf.mp4") : 0u, 10000u);

  // Every detection is where the ground truth says (no false positive on either camera), and
  // the objects are found again on the later frames.
  auto correct = [&](const std::string& name, const Sighting& s) {
    if (name == "liquor bottle") {
      return s.camera == "shelf" &&
             BoxIoU(BoundingBox(s.polygon), LiquorTruth(liquor_, s.frame)) >= 0.5;
    }
    if (s.camera != "hall") return false;
    const Polygon& gesture = name == "old man graffiti" ? old_man : chicken;
    return HullIoU(s.polygon, Map(GrafFrameFromFirst(graf_, s.frame), gesture)) >= 0.5;
  };
  for (const auto& [name, sightings] : seen) {
    ASSERT_TRUE(ids.count(name)) << "a detection of an object never taught: " << name;
    int good = 0;
    for (const Sighting& s : sightings) good += correct(name, s);
    std::cout << "reacquisition: " << name << " detected on " << sightings.size() << " frames, "
              << good << " correct (IoU >= 0.5 with the ground truth)\n";
    EXPECT_EQ(good, static_cast<int>(sightings.size())) << name << ": false detections";
  }
  EXPECT_EQ(seen["old man graffiti"].size(), 2u);
  EXPECT_EQ(seen["chicken graffiti"].size(), 2u);
  EXPECT_GE(seen["liquor bottle"].size(), 10u) << "the bottle is found on few later frames";

  // ---- 3. commands by name --------------------------------------------------------------------
  struct Command {
    std::string text, action, object, camera;
  };
  const std::vector<Command> commands = {
      {"where is the chicken?", "where_is", "chicken graffiti", "hall"},
      {"Go to the old man", "go_to", "old man graffiti", "hall"},
      {"pick up the bottle of liquor", "pick_up", "liquor bottle", "shelf"},
      {"could you bring me the liqour bottle please", "bring", "liquor bottle", "shelf"},
      {"put it on the chicken graffitti", "put", "chicken graffiti", "hall"},
  };
  // --context carries "it" from one call to the next: the put's "it" is the liquor bottle.
  const std::string context = tmp_ + "/plan.ctx";
  for (const Command& c : commands) {
    const json plan = Plan({"--context", context}, c.text, 0);
    ASSERT_EQ(plan.value("status", ""), "ok") << c.text << ": " << plan.dump();
    EXPECT_EQ(plan.at("action"), c.action) << c.text;
    const json& object = plan.at("object");
    EXPECT_EQ(object.at("name"), c.object) << c.text;
    EXPECT_EQ(object.at("id"), ids[c.object]) << c.text;
    ASSERT_FALSE(object.at("last_seen").is_null()) << c.text << ": never seen";
    const json& last = object.at("last_seen");
    EXPECT_EQ(last.at("camera_id"), c.camera) << c.text;
    // Where it was last seen is the last detection the streamers printed for it.
    const Sighting& expected = seen[c.object].back();
    EXPECT_EQ(last.at("timestamp_ns").get<int64_t>(), expected.time_ns) << c.text;
    EXPECT_GT(HullIoU(ToPolygon(last.at("polygon")), expected.polygon), 0.99) << c.text;
    EXPECT_TRUE(correct(c.object, expected)) << c.text;
    std::cout << "command \"" << c.text << "\" -> " << plan.at("action").get<std::string>() << " "
              << c.object << ", last seen by " << c.camera << " on frame " << expected.frame
              << " at centroid (" << plan.at("seen").at("centroid")[0].get<double>() << ", "
              << plan.at("seen").at("centroid")[1].get<double>() << ")\n";
  }

  {
    const json put = Plan({"--context", context}, "put it on the old man graffiti", 0);
    EXPECT_EQ(put.at("carried").at("name"), "liquor bottle") << put.dump();
    EXPECT_EQ(put.at("steps").size(), 1u);
    EXPECT_NE(ReadFile(context).find("liquor bottle"), std::string::npos) << ReadFile(context);
    // Without a context, "it" is nothing: not grounded, exit 3, no object.
    const json alone = Plan({}, "put it on the old man graffiti", 3);
    EXPECT_EQ(alone.value("status", ""), "unknown") << alone.dump();
    EXPECT_TRUE(alone.at("object").is_null());
    // Two steps, each grounded.
    const json two = Plan({}, "go to the old man and then pick up the bottle", 0);
    ASSERT_EQ(two.at("steps").size(), 2u) << two.dump();
    EXPECT_EQ(two.at("steps")[0].at("object").at("name"), "old man graffiti");
    EXPECT_EQ(two.at("steps")[1].at("object").at("name"), "liquor bottle");
    // Negated: refused, never acted on.
    const json no = Plan({}, "don't pick up the liquor bottle", 3);
    EXPECT_EQ(no.value("status", ""), "refused");
    EXPECT_TRUE(no.at("steps").empty());
  }
  const json ambiguous = Plan({}, "where is the graffiti", 3);
  EXPECT_EQ(ambiguous.value("status", ""), "ambiguous");
  EXPECT_TRUE(ambiguous.at("object").is_null());
  EXPECT_EQ(ambiguous.at("candidates").size(), 2u);
  const json unknown = Plan({}, "go to the washing machine", 3);  // 3: not grounded
  EXPECT_EQ(unknown.value("status", ""), "unknown");
  EXPECT_TRUE(unknown.at("object").is_null());

  // "it" across commands read from stdin.
  const Result session =
      Run("session", {kBin + "/client/planner/reacq-plan", "--server", server_, "--json"},
          "pick up the liquor bottle\nput it on the old man graffiti\n");
  EXPECT_EQ(session.exit_code, 0) << session.out << session.err;
  std::istringstream lines(session.out);
  std::string first, second;
  std::getline(lines, first);
  std::getline(lines, second);
  const json put = json::parse(second);
  EXPECT_EQ(put.at("object").at("name"), "old man graffiti");
  EXPECT_EQ(put.at("carried").at("name"), "liquor bottle");

  // --wait: the shelf camera streams again; the planner waits until it sees the bottle.
  const pid_t live =
      Spawn({stream, "--server", server_, "--camera-id", "shelf", "--fps", "2", "--loop", "--start",
             "11", "--step", "10", "--max-frames", "120", "--quiet", liquor_ + "/frames"},
            tmp_ + "/live.out", tmp_ + "/live.err");
  const json waited = Plan({"--wait", "60"}, "find the liquor bottle", 0);
  Stop(live);
  ASSERT_TRUE(waited.contains("wait")) << waited.dump();
  EXPECT_TRUE(waited.at("wait").at("seen").get<bool>()) << waited.dump();
  EXPECT_EQ(waited.at("wait").at("sighting").at("camera_id"), "shelf");
}

}  // namespace
}  // namespace reacq
