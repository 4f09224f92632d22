// Crash injection (issue 12): the real reacq-server on a SQLite file is killed with SIGKILL at a
// random moment while clients teach, rename and delete objects and a Detect stream makes the
// models grow (augmentation, with a small max_views so that most new views replace one).
// Every client records what was acknowledged. After each kill, before restarting:
// PRAGMA integrity_check is "ok" and no object has more than max_views views; after the restart:
// every acknowledged object, name and deletion is there, every view the trial started with is
// there unless a committed replacement took it out, and whatever unacknowledged work the server
// had committed is there whole (an object with its teach view, a replacement with its new view
// and without the old one). Each trial then becomes the next one's baseline.
// Grown views are not acknowledged writes: Detect reports them when they join the model, and
// they are committed off the engine's lock (core/store/write_behind.h), so a kill may lose
// those still queued. The test counts them (bounded by the queue) and checks, once, that a
// graceful stop (SIGTERM) commits every one.
//
// What kill -9 can and cannot show: SIGKILL ends the process but keeps the kernel's page cache,
// so every write() the server made reaches the file even without fsync. This test therefore
// proves that acknowledgements follow commits and that each change is one transaction (no torn
// replacement, no half object), but it cannot prove durability against a power loss: it would
// pass with synchronous=OFF too. That is pinned by
// SqliteObjectStore.DurabilityIsWalWithSynchronousFull (WAL + synchronous=FULL asserted).
//
// REACQ_CRASH_TRIALS sets the number of trials (default 8; the ctest entry labelled `long`
// runs 100), REACQ_CRASH_SEED the seed of the kill moments.
#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/store/write_behind.h"
#include "reacq/v1/reacq.grpc.pb.h"
#include "tests/server/test_util.h"

namespace {

namespace fs = std::filesystem;
using reacq::testing::ContextWithDeadline;

const std::string kServer = REACQ_SERVER_BIN;
constexpr int kMaxViews = 2;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

int EnvInt(const char* name, int fallback) {
  const char* v = std::getenv(name);
  return v != nullptr && *v != '\0' ? std::atoi(v) : fallback;
}

// What the clients saw acknowledged (and what was in flight), under one mutex.
struct Ledger {
  std::mutex mutex;
  std::map<int64_t, std::string> names;             // acknowledged live objects
  std::map<int64_t, std::set<std::string>> renames;  // renames in flight (not acknowledged)
  std::set<std::string> teaches;                     // teaches in flight
  std::set<int64_t> deleted;  // acknowledged deletions, all trials: their ids never come back
  int ids_reused = 0;         // teaches acknowledged with the id of a deleted object
  std::set<int64_t> deleting;                        // deletions in flight
  // Views stored at the trial's start (durable: read back after the previous restart).
  // Views that Detect reports grown are not acknowledged writes: they are committed off the
  // engine's lock (core/store/write_behind.h), and a kill may take those still queued.
  std::map<int64_t, std::set<int64_t>> views;
  std::map<int64_t, int64_t> max_view;               // largest of those view ids per object
  std::map<int64_t, std::set<int64_t>> reported;     // grown views Detect reported this trial
  int teaches_acked = 0, renames_acked = 0, deletes_acked = 0, views_added = 0, replaced = 0;

  void AckView(int64_t object, int64_t view) {
    views[object].insert(view);
    max_view[object] = std::max(max_view[object], view);
  }
};

struct StoredObject {
  std::string name;
  std::set<int64_t> views;
  bool has_user_teach_view = false;
};

class CrashTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(fs::exists(kServer)) << kServer << " is not built";
    char pattern[] = "/tmp/reacq-crash.XXXXXX";
    ASSERT_NE(mkdtemp(pattern), nullptr);
    dir_ = pattern;
    db_ = dir_ + "/objects.db";
    box_png_ = reacq::testing::ReadFileBytes(reacq::testing::SamplePath("box.png"));
    // Frames of the box at scales that differ by >= 1.2x from each other, so that the model
    // keeps growing and, full at max_views, keeps replacing views.
    for (double scale : {0.55, 0.7, 0.9, 1.15, 1.45}) {
      frames_.push_back(reacq::testing::EncodeJpeg(
          reacq::testing::WarpedBox(scale, 5, 320, 240, 640, 480, 7).image, 92));
    }
  }

  void TearDown() override {
    if (server_pid_ > 0) {
      kill(server_pid_, SIGKILL);
      waitpid(server_pid_, nullptr, 0);
    }
    if (HasFailure()) {
      std::cout << "---- server log (tail) ----\n"
                << ReadFile(dir_ + "/server.log").substr(0, 20000) << "(kept " << dir_ << ")\n";
    } else {
      fs::remove_all(dir_);
    }
  }

  void StartServer() {
    const std::string port_file = dir_ + "/port";
    fs::remove(port_file);
    const std::vector<std::string> argv = {kServer,
                                           "--listen",
                                           "127.0.0.1:0",
                                           "--db",
                                           db_,
                                           "--port-file",
                                           port_file,
                                           "--workers",
                                           "2",
                                           "--log-level",
                                           "warn",
                                           "--set",
                                           "max_views=" + std::to_string(kMaxViews),
                                           "--set",
                                           "min_frame_gap=1",
                                           // every frame a reacquisition, so that views are
                                           // added (and replaced) on every scale change
                                           "--set",
                                           "track=false"};
    server_pid_ = fork();
    ASSERT_GE(server_pid_, 0);
    if (server_pid_ == 0) {
      const int log = open((dir_ + "/server.log").c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      dup2(log, 1);
      dup2(log, 2);
      std::vector<char*> args;
      for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      execv(args[0], args.data());
      _exit(127);
    }
    for (int i = 0; i < 1200 && ReadFile(port_file).empty(); ++i) {
      int status = 0;
      ASSERT_EQ(waitpid(server_pid_, &status, WNOHANG), 0)
          << "reacq-server exited:\n"
          << ReadFile(dir_ + "/server.log");
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    }
    const std::string port = ReadFile(port_file);
    ASSERT_FALSE(port.empty()) << "reacq-server did not start";
    channel_ = grpc::CreateChannel("127.0.0.1:" + port.substr(0, port.find('\n')),
                                   grpc::InsecureChannelCredentials());
    stub_ = reacq::v1::Reacquisition::NewStub(channel_);
  }

  // SIGTERM: a graceful stop, which commits the queued writes before the process exits.
  void StopServer() {
    ASSERT_EQ(kill(server_pid_, SIGTERM), 0);
    int status = 0;
    ASSERT_EQ(waitpid(server_pid_, &status, 0), server_pid_);
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status;
    server_pid_ = -1;
  }

  void KillServer() {
    ASSERT_EQ(kill(server_pid_, SIGKILL), 0);
    int status = 0;
    ASSERT_EQ(waitpid(server_pid_, &status, 0), server_pid_);
    ASSERT_TRUE(WIFSIGNALED(status)) << "the server had exited by itself";
    server_pid_ = -1;
  }

  // Clients until `stop`: a teacher, a renamer/deleter and a Detect stream.
  void RunClients(int trial, std::atomic<bool>* stop, Ledger* ledger) {
    std::vector<std::thread> threads;
    threads.emplace_back([&, trial] {
      for (int i = 0; !*stop; ++i) {
        {
          std::lock_guard<std::mutex> lock(ledger->mutex);
          if (ledger->names.size() >= 4) {
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
            continue;
          }
        }
        const std::string name = "t" + std::to_string(trial) + "-" + std::to_string(i);
        {
          std::lock_guard<std::mutex> lock(ledger->mutex);
          ledger->teaches.insert(name);
        }
        reacq::v1::TeachResponse response;
        auto context = ContextWithDeadline(20);
        const grpc::Status status = stub_->Teach(
            context.get(),
            reacq::testing::TeachRequestFor(box_png_, reacq::testing::BoxGesture(), name),
            &response);
        if (!status.ok()) continue;
        std::lock_guard<std::mutex> lock(ledger->mutex);
        if (ledger->deleted.count(response.object().id())) ++ledger->ids_reused;
        ledger->names[response.object().id()] = name;
        ledger->AckView(response.object().id(), response.view_id());
        ++ledger->teaches_acked;
      }
    });
    threads.emplace_back([&, trial] {
      std::mt19937 rng(static_cast<unsigned>(trial) * 7919u + 1u);
      for (int i = 0; !*stop; ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(30));
        int64_t id = 0;
        bool remove = false;
        std::string new_name;
        {
          std::lock_guard<std::mutex> lock(ledger->mutex);
          if (ledger->names.size() < 3) continue;
          auto it = ledger->names.begin();
          std::advance(it, static_cast<long>(rng() % ledger->names.size()));
          id = it->first;
          if (id == anchor_id_) continue;  // kept, so that its model fills and replaces views
          remove = ledger->names.size() >= 4 && rng() % 3 == 0;
          new_name = "r" + std::to_string(trial) + "-" + std::to_string(i);
          if (remove) {
            ledger->deleting.insert(id);
          } else {
            ledger->renames[id].insert(new_name);
          }
        }
        auto context = ContextWithDeadline(20);
        grpc::Status status;
        if (remove) {
          reacq::v1::DeleteObjectRequest request;
          request.set_id(id);
          reacq::v1::DeleteObjectResponse response;
          status = stub_->DeleteObject(context.get(), request, &response);
        } else {
          reacq::v1::RenameObjectRequest request;
          request.set_id(id);
          request.set_new_name(new_name);
          reacq::v1::ObjectInfo response;
          status = stub_->RenameObject(context.get(), request, &response);
        }
        if (!status.ok()) continue;
        std::lock_guard<std::mutex> lock(ledger->mutex);
        if (remove) {
          ledger->names.erase(id);
          ledger->deleted.insert(id);
          ++ledger->deletes_acked;
        } else if (ledger->names.count(id)) {
          ledger->names[id] = new_name;
          ++ledger->renames_acked;
        }
      }
    });
    threads.emplace_back([&] {
      while (!*stop) {
        auto context = ContextWithDeadline(30);
        auto stream = stub_->Detect(context.get());
        // Each trial's stream starts at another scale of the cycle: a trial cut short by a slow
        // machine still shows the anchor a scale its full model lacks (a replacement).
        for (uint64_t seq = 1 + static_cast<uint64_t>(trial); !*stop; ++seq) {
          reacq::v1::DetectResponse response;
          if (!stream->Write(reacq::testing::DetectRequestFor(frames_[seq % frames_.size()], seq)) ||
              !stream->Read(&response)) {
            break;
          }
          std::lock_guard<std::mutex> lock(ledger->mutex);
          for (const reacq::v1::ViewAdded& added : response.views_added()) {
            ++ledger->views_added;
            ledger->reported[added.object_id()].insert(added.view_id());
            if (added.replaced_view_id() != 0) {
              ++ledger->replaced;
              ledger->reported[added.object_id()].erase(added.replaced_view_id());
            }
          }
        }
        context->TryCancel();
        stream->Finish();
        if (!*stop) std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    });
    for (std::thread& t : threads) t.join();
  }

  // Straight from the file (a separate connection, as after a crash): integrity and views.
  void CheckFile() {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open_v2(db_.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
    sqlite3_stmt* stmt = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &stmt, nullptr), SQLITE_OK);
    ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
    EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0)), "ok");
    sqlite3_finalize(stmt);
    ASSERT_EQ(sqlite3_prepare_v2(db,
                                 "SELECT object_id, COUNT(*) FROM views GROUP BY object_id "
                                 "ORDER BY 2 DESC LIMIT 1",
                                 -1, &stmt, nullptr),
              SQLITE_OK);
    if (sqlite3_step(stmt) == SQLITE_ROW) {
      EXPECT_LE(sqlite3_column_int(stmt, 1), kMaxViews)
          << "object " << sqlite3_column_int64(stmt, 0) << " has more than max_views views";
    }
    sqlite3_finalize(stmt);
    sqlite3_close(db);
  }

  std::map<int64_t, StoredObject> Stored() {
    std::map<int64_t, StoredObject> out;
    reacq::v1::ListObjectsResponse list;
    auto context = ContextWithDeadline(20);
    EXPECT_TRUE(stub_->ListObjects(context.get(), {}, &list).ok());
    for (const reacq::v1::ObjectInfo& summary : list.objects()) {
      reacq::v1::GetObjectRequest request;
      request.set_id(summary.id());
      reacq::v1::ObjectInfo o;
      auto c = ContextWithDeadline(20);
      EXPECT_TRUE(stub_->GetObject(c.get(), request, &o).ok());
      StoredObject s;
      s.name = o.name();
      for (const reacq::v1::ViewInfo& v : o.views()) {
        s.views.insert(v.id());
        if (v.id() == 1 && v.from_user()) s.has_user_teach_view = true;
      }
      out[o.id()] = s;
    }
    return out;
  }

  std::string dir_, db_, box_png_;
  std::vector<std::string> frames_;
  pid_t server_pid_ = -1;
  int64_t anchor_id_ = -1;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<reacq::v1::Reacquisition::Stub> stub_;
};

TEST_F(CrashTest, KillNineAtRandomMomentsLosesNothingAcknowledged) {
  const int trials = EnvInt("REACQ_CRASH_TRIALS", 8);
  std::mt19937 rng(static_cast<unsigned>(EnvInt("REACQ_CRASH_SEED", 12)));
  std::uniform_int_distribution<int> kill_after_ms(300, 2000);
  StartServer();
  Ledger ledger;
  {
    reacq::v1::TeachResponse response;
    auto context = ContextWithDeadline(30);
    ASSERT_TRUE(stub_->Teach(context.get(),
                             reacq::testing::TeachRequestFor(
                                 box_png_, reacq::testing::BoxGesture(), "anchor"),
                             &response)
                    .ok());
    anchor_id_ = response.object().id();
    ledger.names[anchor_id_] = "anchor";
    ledger.AckView(anchor_id_, response.view_id());
    // Fill the anchor's model, so that each view it gets in the trials replaces one.
    auto stream_context = ContextWithDeadline(120);
    auto stream = stub_->Detect(stream_context.get());
    for (uint64_t seq = 1; seq < 100 && ledger.views[anchor_id_].size() < kMaxViews; ++seq) {
      reacq::v1::DetectResponse r;
      ASSERT_TRUE(stream->Write(
                      reacq::testing::DetectRequestFor(frames_[seq % frames_.size()], seq)) &&
                  stream->Read(&r));
      for (const reacq::v1::ViewAdded& added : r.views_added()) {
        ledger.AckView(added.object_id(), added.view_id());
        if (added.replaced_view_id() != 0) {
          ledger.views[added.object_id()].erase(added.replaced_view_id());
        }
      }
    }
    stream->WritesDone();
    ASSERT_TRUE(stream->Finish().ok());
    ASSERT_EQ(ledger.views[anchor_id_].size(), static_cast<size_t>(kMaxViews));
    // A graceful stop commits every view Detect reported (the write queue is flushed).
    StopServer();
    StartServer();
    const std::map<int64_t, StoredObject> stored = Stored();
    ASSERT_TRUE(stored.count(anchor_id_));
    EXPECT_EQ(stored.at(anchor_id_).views, ledger.views[anchor_id_])
        << "a graceful stop lost (or invented) grown views";
  }
  int total_views = 0, total_replaced = 0, total_teaches = 0, total_renames = 0,
      total_deletes = 0, unacked_teaches_kept = 0, total_lost_views = 0;
  // Under load (a shared CI machine) a trial's few hundred ms may hold no view replacement:
  // past `trials`, trials go on (up to 8x) until every kind of change has been exercised, so
  // that the coverage checks at the end depend on the work done, not on the machine's speed.
  const auto covered = [&] {
    return total_teaches > 0 && total_renames + total_deletes > 0 && total_replaced > 0;
  };
  int trials_run = 0;
  for (int trial = 0; (trial < trials || (!covered() && trial < 8 * trials)) && !HasFailure();
       ++trial, ++trials_run) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    std::atomic<bool> stop{false};
    const int delay = kill_after_ms(rng);
    std::thread clients([&] { RunClients(trial, &stop, &ledger); });
    std::this_thread::sleep_for(std::chrono::milliseconds(delay));
    KillServer();
    stop = true;
    clients.join();
    CheckFile();
    StartServer();
    const std::map<int64_t, StoredObject> stored = Stored();
    std::lock_guard<std::mutex> lock(ledger.mutex);
    for (const auto& [id, name] : ledger.names) {
      if (ledger.deleting.count(id)) continue;  // deleted or not: both are right
      ASSERT_TRUE(stored.count(id)) << "acknowledged object " << id << " '" << name << "' lost";
      const std::string& now = stored.at(id).name;
      EXPECT_TRUE(now == name || ledger.renames[id].count(now))
          << "object " << id << " is '" << now << "', acknowledged as '" << name << "'";
      // Acknowledged views are kept, except those an unacknowledged (committed) replacement
      // took out: each such replacement brings a view id newer than any acknowledged one.
      const std::set<int64_t>& have = stored.at(id).views;
      int missing = 0, newer = 0;
      for (int64_t v : ledger.views[id]) missing += have.count(v) ? 0 : 1;
      for (int64_t v : have) newer += v > ledger.max_view[id] ? 1 : 0;
      EXPECT_LE(missing, newer) << "object " << id << " lost a view it held at the trial's start";
      // Reported grown views lost with the kill: still queued, at most the queue's bound.
      int lost = 0;
      for (int64_t v : ledger.reported[id]) lost += have.count(v) ? 0 : 1;
      EXPECT_LE(lost, 2 * static_cast<int>(reacq::WriteBehindStore::kDefaultViewCapacity));
      total_lost_views += lost;
      EXPECT_TRUE(have.count(1)) << "object " << id << " lost its teach view";
      EXPECT_LE(static_cast<int>(have.size()), kMaxViews);
    }
    for (int64_t id : ledger.deleted) {
      EXPECT_FALSE(stored.count(id)) << "acknowledged deletion of object " << id << " undone";
    }
    for (const auto& [id, object] : stored) {
      const bool acknowledged = ledger.names.count(id) > 0 || ledger.deleting.count(id) > 0;
      if (!acknowledged) {
        // Committed but not acknowledged: a teach in flight, there whole.
        EXPECT_TRUE(ledger.teaches.count(object.name))
            << "object " << id << " '" << object.name << "' appeared from nowhere";
        ++unacked_teaches_kept;
      }
      EXPECT_TRUE(object.has_user_teach_view) << "object " << id << " is half there";
      EXPECT_LE(static_cast<int>(object.views.size()), kMaxViews);
    }
    std::printf(
        "trial %d: killed after %d ms; acknowledged teaches %d, renames %d, deletes %d, views "
        "added %d (replacing %d); %zu objects after restart\n",
        trial, delay, ledger.teaches_acked, ledger.renames_acked, ledger.deletes_acked,
        ledger.views_added, ledger.replaced, stored.size());
    total_views += ledger.views_added;
    total_replaced += ledger.replaced;
    total_teaches += ledger.teaches_acked;
    total_renames += ledger.renames_acked;
    total_deletes += ledger.deletes_acked;
    // The stored state is the next trial's baseline.
    Ledger next;
    for (const auto& [id, object] : stored) {
      next.names[id] = object.name;
      for (int64_t v : object.views) next.AckView(id, v);
    }
    ledger.names = next.names;
    ledger.views = next.views;
    ledger.max_view = next.max_view;
    ledger.reported.clear();
    ledger.renames.clear();
    ledger.teaches.clear();
    ledger.deleting.clear();
    ledger.teaches_acked = ledger.renames_acked = ledger.deletes_acked = 0;
    ledger.views_added = ledger.replaced = 0;
  }
  std::printf(
      "%d trials (%d asked): acknowledged %d teaches, %d renames, %d deletes, %d views added of "
      "which %d replaced a view (%d reported views lost, still queued at the kill); %d "
      "unacknowledged teaches found committed whole\n",
      trials_run, trials, total_teaches, total_renames, total_deletes, total_views, total_replaced,
      total_lost_views, unacked_teaches_kept);
  // The trials did exercise every kind of change, replacements with the model full included.
  EXPECT_GT(total_teaches, 0);
  EXPECT_GT(total_renames + total_deletes, 0);
  EXPECT_GT(total_replaced, 0);
  EXPECT_EQ(ledger.ids_reused, 0) << "a deleted object's id was handed out again";
}

}  // namespace
