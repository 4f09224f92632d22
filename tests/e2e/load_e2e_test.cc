// Bounded memory under the heaviest legal load (issue 12): the real reacq-server with its
// default limits, max_detect_streams Detect streams each sending max-size (4096x4096) textured
// JPEG frames as fast as it can, plus concurrent Teach calls on max-size frames. The server's
// peak RSS (VmHWM) must stay under the bound it reports (GetServerInfo
// limits.memory_bound_bytes, the formula of docs/MEMORY.md) and under 2 GB; every frame sent is
// answered or counted as dropped. Before issue 12 one such Teach peaked at 3.9 GB.
// REACQ_LOAD_FRAMES sets the frames per stream (default 2).
#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "reacq/v1/reacq.grpc.pb.h"
#include "tests/server/test_util.h"

namespace {

namespace fs = std::filesystem;
using reacq::testing::ContextWithDeadline;

const std::string kServer = REACQ_SERVER_BIN;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

int64_t StatusKb(pid_t pid, const std::string& key) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) return std::stoll(line.substr(key.size() + 1));
  }
  return -1;
}

// Seeded texture with structure at every scale: SIFT finds tens of thousands of keypoints.
std::string TexturedJpeg(int size, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat coarse(size / 8, size / 8, CV_8UC3);
  rng.fill(coarse, cv::RNG::UNIFORM, 0, 256);
  cv::Mat image;
  cv::resize(coarse, image, cv::Size(size, size), 0, 0, cv::INTER_CUBIC);
  cv::Mat fine(size, size, CV_8UC3);
  rng.fill(fine, cv::RNG::UNIFORM, -40, 40);
  cv::add(image, fine, image, cv::noArray(), CV_8UC3);
  for (int i = 0; i < 400; ++i) {
    const cv::Point c(rng.uniform(0, size), rng.uniform(0, size));
    cv::circle(image, c, rng.uniform(5, 120), cv::Scalar::all(rng.uniform(0, 256)), -1);
  }
  return reacq::testing::EncodeJpeg(image, 85);
}

TEST(LoadEndToEnd, MaxSizeFramesOnEveryStreamPlusTeachStayUnderTheMemoryBound) {
  ASSERT_TRUE(fs::exists(kServer)) << kServer << " is not built";
  char pattern[] = "/tmp/reacq-load.XXXXXX";
  ASSERT_NE(mkdtemp(pattern), nullptr);
  const std::string dir = pattern;
  const std::string port_file = dir + "/port";
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const int log = open((dir + "/server.log").c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    dup2(log, 1);
    dup2(log, 2);
    execl(kServer.c_str(), kServer.c_str(), "--listen", "127.0.0.1:0", "--db",
          (dir + "/objects.db").c_str(), "--port-file", port_file.c_str(), "--log-level", "warn",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  for (int i = 0; i < 1200 && ReadFile(port_file).empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  const std::string port = ReadFile(port_file);
  ASSERT_FALSE(port.empty()) << ReadFile(dir + "/server.log");
  auto channel = grpc::CreateChannel("127.0.0.1:" + port.substr(0, port.find('\n')),
                                     grpc::InsecureChannelCredentials());
  auto stub = reacq::v1::Reacquisition::NewStub(channel);
  reacq::v1::ServerInfo info;
  {
    auto context = ContextWithDeadline(30);
    ASSERT_TRUE(stub->GetServerInfo(context.get(), {}, &info).ok());
  }
  const reacq::v1::ServerLimits& limits = info.limits();
  const int streams = limits.max_detect_streams();
  const int size = std::min(limits.max_image_width(), limits.max_image_height());
  const int frames_per_stream = std::max(
      1, std::atoi(std::getenv("REACQ_LOAD_FRAMES") ? std::getenv("REACQ_LOAD_FRAMES") : "2"));
  const std::vector<std::string> frames = {TexturedJpeg(size, 1), TexturedJpeg(size, 2)};
  std::printf(
      "limits: %d streams, %dx%d px, workers %d, teach %d, queued %lld MB; frame %zu "
      "bytes; reported bound %.0f MB\n",
      streams, size, size, limits.workers(), limits.max_concurrent_teach(),
      static_cast<long long>(limits.max_queued_bytes() >> 20), frames[0].size(),
      static_cast<double>(limits.memory_bound_bytes()) / 1e6);

  const int64_t rss_idle_kb = StatusKb(pid, "VmRSS");
  std::atomic<int> answered{0}, dropped{0}, unaccounted{0}, teach_ok{0}, teach_refused{0};
  std::atomic<int> stream_errors{0};
  std::vector<std::thread> threads;
  const auto t0 = std::chrono::steady_clock::now();
  for (int s = 0; s < streams; ++s) {
    threads.emplace_back([&, s] {
      auto context = ContextWithDeadline(900);
      auto stream = stub->Detect(context.get());
      for (int i = 0; i < frames_per_stream; ++i) {
        stream->Write(reacq::testing::DetectRequestFor(frames[(s + i) % 2], i + 1,
                                                       "cam" + std::to_string(s)));
      }
      stream->WritesDone();
      reacq::v1::DetectResponse response;
      int got = 0;
      uint64_t dropped_total = 0;
      while (stream->Read(&response)) {
        ++got;
        dropped_total = response.frames_dropped_total();
      }
      if (!stream->Finish().ok()) ++stream_errors;
      answered += got;
      dropped += static_cast<int>(dropped_total);
      // Drops after the last response are not reported; a stream's frames are all answered or
      // dropped before it, or dropped after the last answer (then counted in the server stats).
      if (got + static_cast<int>(dropped_total) > frames_per_stream) ++unaccounted;
    });
  }
  for (int t = 0; t < 3; ++t) {
    threads.emplace_back([&, t] {
      auto context = ContextWithDeadline(900);
      reacq::v1::TeachResponse response;
      const double m = size * 0.2;
      const grpc::Status status = stub->Teach(
          context.get(),
          reacq::testing::TeachRequestFor(
              frames[t % 2], {{m, m}, {size - m, m}, {size - m, size - m}, {m, size - m}},
              "big " + std::to_string(t)),
          &response);
      if (status.ok()) {
        ++teach_ok;
        EXPECT_LE(response.num_keypoints(), limits.max_view_keypoints());
      } else {
        EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
            << status.error_message();
        ++teach_refused;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const int64_t peak_kb = StatusKb(pid, "VmHWM");
  reacq::v1::ServerInfo after;
  {
    auto context = ContextWithDeadline(30);
    ASSERT_TRUE(stub->GetServerInfo(context.get(), {}, &after).ok());
  }
  const int sent = streams * frames_per_stream;
  std::printf(
      "%d frames sent on %d streams in %.1f s: %d answered, %lld dropped (server count); teach "
      "%d ok, %d refused (RESOURCE_EXHAUSTED); RSS idle %.0f MB, peak %.0f MB; bound %.0f MB\n",
      sent, streams, seconds, answered.load(), static_cast<long long>(after.frames_dropped()),
      teach_ok.load(), teach_refused.load(), rss_idle_kb / 1024.0, peak_kb / 1024.0,
      static_cast<double>(after.limits().memory_bound_bytes()) / 1e6);
  EXPECT_EQ(stream_errors.load(), 0);
  EXPECT_EQ(unaccounted.load(), 0);
  EXPECT_EQ(answered.load() + after.frames_dropped(), sent) << "a frame was lost";
  EXPECT_GT(teach_ok.load(), 0);
  EXPECT_LT(peak_kb * 1024, after.limits().memory_bound_bytes());
  EXPECT_LT(peak_kb * 1024, int64_t{2} * 1000 * 1000 * 1000);
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  if (!HasFailure()) fs::remove_all(dir);
}

}  // namespace
