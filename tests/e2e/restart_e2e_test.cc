// End to end with the real binaries: reacq-server on a temporary SQLite database and a free
// port, driven by reacqctl exactly as a user or a script would. The main case teaches the
// Oxford graffiti (oxford_graf frame 1, the gesture of teach.txt), streams the other frames so
// that augmentation adds views, kills the server with SIGKILL, starts it again on the same file,
// and reacquires the object with the same id and every augmented view. Objects and views before
// and after are printed. Cases on the shared data skip with a message when it is absent; the
// others use samples/.
#include <fcntl.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "server/store/sqlite_object_store.h"
#include "tests/server/test_util.h"

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using ::testing::HasSubstr;

const std::string kServer = REACQ_SERVER_BIN;
const std::string kCtl = REACQCTL_BIN;
const std::string kWarps = REACQ_MAKE_WARPS_BIN;
const std::string kData = REACQ_DATA_DIR;
const std::string kSamples = std::string(REACQ_SOURCE_DIR) + "/samples";

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Starts `argv` with stdout/stderr to files and `env` added to the environment.
pid_t Spawn(const std::vector<std::string>& argv, const std::string& out, const std::string& err,
            const std::vector<std::string>& env = {}) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int o = open(out.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    const int e = open(err.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    dup2(o, 1);
    dup2(e, 2);
    const int null = open("/dev/null", O_RDONLY);
    dup2(null, 0);
    for (const std::string& kv : env) putenv(const_cast<char*>(kv.c_str()));
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  return pid;
}

struct Result {
  int code = -1;
  std::string out;
  std::string err;
};

class EndToEnd : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const std::string& bin : {kServer, kCtl, kWarps}) {
      ASSERT_TRUE(fs::exists(bin)) << bin << " is not built";
    }
    char pattern[] = "/tmp/reacq-e2e.XXXXXX";
    ASSERT_NE(mkdtemp(pattern), nullptr);
    dir_ = pattern;
    db_ = dir_ + "/db/objects.db";
  }

  void TearDown() override {
    if (server_pid_ > 0) {
      kill(server_pid_, SIGKILL);
      waitpid(server_pid_, nullptr, 0);
    }
    if (HasFailure()) {
      std::cout << "---- server log ----\n"
                << ReadFile(dir_ + "/server.log") << "(kept " << dir_ << ")\n";
    } else {
      fs::remove_all(dir_);
    }
  }

  // Starts reacq-server on db_ and a free port; returns once it listens.
  void StartServer(const std::vector<std::string>& extra = {}) {
    const std::string port_file = dir_ + "/port";
    fs::remove(port_file);
    std::vector<std::string> argv = {kServer, "--listen",    "127.0.0.1:0", "--db",
                                     db_,     "--port-file", port_file};
    argv.insert(argv.end(), extra.begin(), extra.end());
    std::ofstream(dir_ + "/server.log", std::ios::app) << "==== start ====\n";
    server_pid_ = Spawn(argv, dir_ + "/server.out", dir_ + "/server.log");
    for (int i = 0; i < 600 && ReadFile(port_file).empty(); ++i) {
      int status = 0;
      ASSERT_EQ(waitpid(server_pid_, &status, WNOHANG), 0) << "reacq-server exited:\n"
                                                           << ReadFile(dir_ + "/server.log");
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    const std::string port = ReadFile(port_file);
    ASSERT_FALSE(port.empty()) << "reacq-server did not start:\n" << ReadFile(dir_ + "/server.log");
    address_ = "127.0.0.1:" + port.substr(0, port.find('\n'));
  }

  // kill -9: no shutdown, no checkpoint, no destructor.
  void KillServer() {
    ASSERT_GT(server_pid_, 0);
    ASSERT_EQ(kill(server_pid_, SIGKILL), 0);
    int status = 0;
    ASSERT_EQ(waitpid(server_pid_, &status, 0), server_pid_);
    ASSERT_TRUE(WIFSIGNALED(status));
    EXPECT_EQ(WTERMSIG(status), SIGKILL);
    server_pid_ = -1;
  }

  Result Run(const std::vector<std::string>& argv, const std::vector<std::string>& env = {}) {
    const std::string out = dir_ + "/run.out", err = dir_ + "/run.err";
    fs::remove(out);
    fs::remove(err);
    const pid_t pid = Spawn(argv, out, err, env);
    int status = 0;
    waitpid(pid, &status, 0);
    Result r;
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    r.out = ReadFile(out);
    r.err = ReadFile(err);
    return r;
  }

  Result Ctl(std::vector<std::string> args) {
    args.insert(args.begin(), {kCtl, "--server", address_});
    return Run(args);
  }

  json CtlJson(const std::vector<std::string>& args) {
    std::vector<std::string> with = args;
    with.push_back("--json");
    const Result r = Ctl(with);
    EXPECT_EQ(r.code, 0) << r.err;
    return r.code == 0 ? json::parse(r.out) : json();
  }

  std::vector<json> CtlJsonLines(const std::vector<std::string>& args) {
    std::vector<std::string> with = args;
    with.insert(with.begin(), "--json");
    const Result r = Ctl(with);
    EXPECT_EQ(r.code, 0) << r.err;
    std::vector<json> lines;
    std::istringstream in(r.out);
    std::string line;
    while (std::getline(in, line)) {
      if (!line.empty()) lines.push_back(json::parse(line));
    }
    return lines;
  }

  // "objects=1: #1 'graf' views=3 [1 user 967 kp, 2 aug 703 kp, ...]"
  static std::string Describe(const json& list, const std::vector<json>& objects) {
    std::ostringstream out;
    out << "objects=" << list.size();
    for (const json& o : objects) {
      out << "\n    #" << o["id"] << " '" << o["name"].get<std::string>()
          << "' views=" << o["views"] << ":";
      for (const json& v : o["view_list"]) {
        out << " [view " << v["id"] << (v["from_user"].get<bool>() ? " user " : " augmented ")
            << v["num_keypoints"] << " kp, scale " << v["scale_to_teach"].get<double>() << "]";
      }
    }
    return out.str();
  }

  std::string dir_, db_, address_;
  pid_t server_pid_ = -1;
};

// teach.txt: "FRAME x1 y1 x2 y2 ..." -> (frame, "x1,y1 x2,y2 ...").
std::pair<int, std::string> ReadTeach(const std::string& path) {
  std::istringstream in(ReadFile(path));
  int frame = 0;
  in >> frame;
  std::string polygon;
  double x, y;
  while (in >> x >> y) polygon += std::to_string(x) + "," + std::to_string(y) + " ";
  return {frame, polygon};
}

std::string FramePath(const std::string& sequence, int n) {
  char name[16];
  std::snprintf(name, sizeof name, "%06d.jpg", n);
  return sequence + "/frames/" + name;
}

TEST_F(EndToEnd, GrafTeachStreamKill9RestartReacquiresWithAugmentedViews) {
  const std::string graf = kData + "/sequences/oxford_graf";
  if (!fs::exists(graf + "/teach.txt")) {
    GTEST_SKIP() << "shared data absent (no " << graf
                 << "/teach.txt; set -DREACQ_DATA_DIR=...): the graf restart test needs it";
  }
  // oxford_graf is 6 stills of one wall from 20 to 60 degrees: there is no robot pose and no
  // video between them, so the frame-gap floor of augmentation is set to 1 (default 5 frames,
  // meant for 2 Hz video) for views to be added within the sequence.
  const std::vector<std::string> server_flags = {"--set", "min_frame_gap=1"};
  ASSERT_NO_FATAL_FAILURE(StartServer(server_flags));
  const auto [teach_frame, polygon] = ReadTeach(graf + "/teach.txt");
  ASSERT_EQ(teach_frame, 1);
  const json taught = CtlJson({"teach", "--image", FramePath(graf, 1), "--polygon", polygon,
                               "--name", "graffiti", "--camera", "wall"});
  ASSERT_TRUE(taught.contains("id"));
  const int64_t id = taught["id"];
  std::cout << "taught 'graffiti' as object " << id << " (" << taught["view_keypoints"]
            << " keypoints)\n";

  std::vector<std::string> detect = {"detect", "--camera", "wall"};
  for (int n = 2; n <= 6; ++n) detect.push_back(FramePath(graf, n));
  const std::vector<json> lines = CtlJsonLines(detect);
  ASSERT_EQ(lines.size(), 5u);
  int detected = 0, added = 0;
  for (size_t i = 0; i < lines.size(); ++i) {
    const json& l = lines[i];
    std::cout << "  frame " << i + 2 << ": ";
    for (const json& d : l["detections"]) {
      EXPECT_EQ(d["id"], id);
      std::cout << d["name"].get<std::string>() << " confidence " << d["confidence"] << " view "
                << d["view_id"] << " ";
      ++detected;
    }
    for (const json& v : l["views_added"]) {
      std::cout << "+view " << v["view_id"] << " ";
      ++added;
    }
    std::cout << "\n";
  }
  EXPECT_GE(detected, 2) << "graf frames 2 and 3 are easy";
  ASSERT_GE(added, 1) << "no view was added: nothing to check across the restart";

  const json list_before = CtlJson({"list"});
  const json before = CtlJson({"get", std::to_string(id)});
  ASSERT_EQ(before["views"], 1 + added);
  std::cout << "before kill -9: " << Describe(list_before, {before}) << "\n";
  // Grown views are committed off the engine's lock, after the response that reports them
  // (core/store/write_behind.h): what kill -9 must keep is what was committed. Read from the
  // file (a connection of its own, as a shell would) until the writer's pass has them.
  const auto stored_views = [&] {
    sqlite3* db = nullptr;
    int64_t n = -1;
    if (sqlite3_open_v2(db_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
      sqlite3_stmt* stmt = nullptr;
      const std::string sql = "SELECT count(*) FROM views WHERE object_id = " + 
          std::to_string(id);
      if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr) == SQLITE_OK &&
          sqlite3_step(stmt) == SQLITE_ROW) {
        n = sqlite3_column_int64(stmt, 0);
      }
      sqlite3_finalize(stmt);
    }
    sqlite3_close(db);
    return n;
  };
  ASSERT_TRUE(reacq::testing::WaitFor([&] { return stored_views() == 1 + added; }, 10.0))
      << "the file holds " << stored_views() << " views, " << 1 + added << " reported";
  const bool wal_present = fs::exists(db_ + "-wal") && fs::file_size(db_ + "-wal") > 0;

  ASSERT_NO_FATAL_FAILURE(KillServer());
  std::cout << "killed reacq-server with SIGKILL (WAL file "
            << (wal_present ? "present, not checkpointed" : "absent") << ")\n";
  ASSERT_NO_FATAL_FAILURE(StartServer(server_flags));

  const json list_after = CtlJson({"list"});
  const json after = CtlJson({"get", std::to_string(id)});
  std::cout << "after restart:  " << Describe(list_after, {after}) << "\n";
  ASSERT_EQ(list_after.size(), list_before.size());
  EXPECT_EQ(after["id"], id);
  EXPECT_EQ(after["name"], "graffiti");
  EXPECT_EQ(after["views"], before["views"]);
  ASSERT_EQ(after["view_list"].size(), before["view_list"].size());
  for (size_t i = 0; i < before["view_list"].size(); ++i) {
    EXPECT_EQ(after["view_list"][i]["id"], before["view_list"][i]["id"]);
    EXPECT_EQ(after["view_list"][i]["num_keypoints"], before["view_list"][i]["num_keypoints"]);
    EXPECT_EQ(after["view_list"][i]["from_user"], before["view_list"][i]["from_user"]);
  }
  EXPECT_EQ(after["last_seen"], before["last_seen"]);

  // Reacquire: the same id, from the reloaded models (augmented views included).
  const std::vector<json> again =
      CtlJsonLines({"detect", "--camera", "wall", FramePath(graf, 3), FramePath(graf, 4)});
  ASSERT_EQ(again.size(), 2u);
  int reacquired = 0;
  for (size_t i = 0; i < again.size(); ++i) {
    for (const json& d : again[i]["detections"]) {
      EXPECT_EQ(d["id"], id);
      ++reacquired;
      std::cout << "after restart, frame " << i + 3 << ": reacquired object " << d["id"]
                << " confidence " << d["confidence"] << " via view " << d["view_id"]
                << (d["view_id"] != 1 ? " (an augmented view)" : "") << "\n";
    }
  }
  EXPECT_GE(reacquired, 1);
}

TEST_F(EndToEnd, SamplesTeachStreamKill9RestartKeepsObjectAndViews) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--set", "min_frame_gap=1"}));
  const Result warps = Run({kWarps, kSamples + "/box_in_scene.png", dir_ + "/warps", "3"});
  ASSERT_EQ(warps.code, 0) << warps.err;
  const json taught = CtlJson({"teach", "--image", kSamples + "/box.png", "--polygon",
                               "4,4 319,4 319,218 4,218", "--name", "box"});
  const int64_t id = taught["id"];
  const std::vector<json> lines =
      CtlJsonLines({"detect", kSamples + "/box_in_scene.png", dir_ + "/warps/warp_01.png",
                    dir_ + "/warps/warp_02.png", dir_ + "/warps/warp_03.png"});
  ASSERT_EQ(lines.size(), 4u);
  ASSERT_EQ(lines[0]["detections"].size(), 1u);
  EXPECT_EQ(lines[0]["detections"][0]["name"], "box");
  const json before = CtlJson({"get", std::to_string(id)});
  std::cout << "before kill -9: " << Describe(CtlJson({"list"}), {before}) << "\n";
  EXPECT_GE(before["views"].get<int>(), 2) << "the box at half scale should have added a view";

  ASSERT_NO_FATAL_FAILURE(KillServer());
  ASSERT_NO_FATAL_FAILURE(StartServer({"--set", "min_frame_gap=1"}));
  const json after = CtlJson({"get", std::to_string(id)});
  std::cout << "after restart:  " << Describe(CtlJson({"list"}), {after}) << "\n";
  EXPECT_EQ(after["name"], "box");
  EXPECT_EQ(after["views"], before["views"]);
  const std::vector<json> again = CtlJsonLines({"detect", kSamples + "/box_in_scene.png"});
  ASSERT_EQ(again.size(), 1u);
  ASSERT_EQ(again[0]["detections"].size(), 1u);
  EXPECT_EQ(again[0]["detections"][0]["id"], id);
  // A second teach of the same name is refused with the server's message and exit 1.
  const Result duplicate = Ctl({"teach", "--image", kSamples + "/box.png", "--polygon",
                                "4,4 319,4 319,218 4,218", "--name", "BOX"});
  EXPECT_EQ(duplicate.code, 1);
  EXPECT_THAT(duplicate.err, HasSubstr("ALREADY_EXISTS"));
}

TEST_F(EndToEnd, DefaultDatabaseUnderXdgDataHomeAndGracefulStop) {
  const std::string port_file = dir_ + "/port";
  const std::string xdg = "XDG_DATA_HOME=" + dir_ + "/xdg";
  server_pid_ = Spawn({kServer, "--listen", "127.0.0.1:0", "--port-file", port_file},
                      dir_ + "/server.out", dir_ + "/server.log", {xdg});
  for (int i = 0; i < 600 && ReadFile(port_file).empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_FALSE(ReadFile(port_file).empty()) << ReadFile(dir_ + "/server.log");
  address_ = "127.0.0.1:" + ReadFile(port_file).substr(0, ReadFile(port_file).find('\n'));
  const std::string db = dir_ + "/xdg/reacq/objects.db";
  EXPECT_TRUE(fs::exists(db));
  const json info = CtlJson({"info"});
  EXPECT_EQ(info["store"], "sqlite:" + db);
  EXPECT_EQ(Ctl({"health"}).out, "SERVING\n");
  // SIGTERM: a clean stop, exit 0, the WAL checkpointed into the database file.
  ASSERT_EQ(kill(server_pid_, SIGTERM), 0);
  int status = 0;
  ASSERT_EQ(waitpid(server_pid_, &status, 0), server_pid_);
  server_pid_ = -1;
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_THAT(ReadFile(dir_ + "/server.log"), HasSubstr("stopped"));
  EXPECT_FALSE(fs::exists(db + "-wal"));
}

TEST_F(EndToEnd, RefusesADatabaseInUseOrOfAnotherSchemaVersion) {
  ASSERT_NO_FATAL_FAILURE(StartServer());
  const Result second = Run({kServer, "--listen", "127.0.0.1:0", "--db", db_});
  EXPECT_EQ(second.code, 1);
  EXPECT_THAT(second.err, HasSubstr("is in use by another process"));
  ASSERT_NO_FATAL_FAILURE(KillServer());

  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(db_.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE schema_version SET version = 99", nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  const Result newer = Run({kServer, "--listen", "127.0.0.1:0", "--db", db_});
  EXPECT_EQ(newer.code, 1);
  EXPECT_THAT(newer.err, HasSubstr("has schema version 99; this reacq-server reads schema "
                                   "version " +
                                   std::to_string(reacq::SqliteObjectStore::kSchemaVersion)));
}

// What grpcurl needs, from the real binary: the services listed, and each one's file.
TEST_F(EndToEnd, ReflectionListsAndDescribesEveryService) {
  ASSERT_NO_FATAL_FAILURE(StartServer());
  auto channel = grpc::CreateChannel(address_, grpc::InsecureChannelCredentials());
  // ServerReflectionRequest { list_services = "*" } (field 7).
  const std::string services = reacq::testing::ReflectionCall(channel, std::string("\x3a\x01*", 3));
  EXPECT_THAT(services, HasSubstr("reacq.v1.Reacquisition"));
  EXPECT_THAT(services, HasSubstr("grpc.health.v1.Health"));
  EXPECT_THAT(services, HasSubstr("grpc.reflection.v1alpha.ServerReflection"));
  // ServerReflectionRequest { file_containing_symbol = S } (field 4).
  auto file_of = [&](const std::string& symbol) {
    return reacq::testing::ReflectionCall(
        channel, std::string("\x22") + static_cast<char>(symbol.size()) + symbol);
  };
  EXPECT_THAT(file_of("reacq.v1.Reacquisition"), HasSubstr("reacq/v1/reacq.proto"));
  EXPECT_THAT(file_of("grpc.health.v1.Health"), HasSubstr("grpc/health/v1/health.proto"));
}

TEST_F(EndToEnd, EveryProgramHasHelpAndRefusesBadFlags) {
  for (const std::string& bin : {kServer, kCtl}) {
    const Result help = Run({bin, "--help"});
    EXPECT_EQ(help.code, 0) << bin;
    EXPECT_THAT(help.out, HasSubstr("Usage: ")) << bin;
    EXPECT_EQ(Run({bin, "--no-such-flag"}).code, 2) << bin;
  }
  EXPECT_THAT(Run({kServer, "--help"}).out, HasSubstr("--listen HOST:PORT"));
  EXPECT_THAT(Run({kCtl, "--help"}).out, HasSubstr("teach --image FILE --polygon"));
  EXPECT_THAT(Run({kServer, "--version"}).out, HasSubstr("reacq-server "));
  EXPECT_THAT(Run({kServer, "--list-options"}).out, HasSubstr("s_min"));
  EXPECT_EQ(Run({kWarps, "--help"}).code, 0);
  const Result config = Run({kServer, "--print-config", "--queue-depth", "3"});
  EXPECT_EQ(config.code, 0);
  EXPECT_THAT(config.out, HasSubstr("queue_depth = 3"));
  const Result example =
      Run({kServer, "--config", std::string(REACQ_SOURCE_DIR) + "/deploy/reacq-server.conf",
           "--print-config"});
  EXPECT_EQ(example.code, 0) << "deploy/reacq-server.conf must parse: " << example.err;
}

}  // namespace
