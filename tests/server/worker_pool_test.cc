// server/worker_pool.h: the pool that runs frames and teaches, and CatchFaults.
#include "server/worker_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <new>
#include <stdexcept>
#include <thread>
#include <vector>

namespace reacq::server {
namespace {

TEST(WorkerPool, RunsEveryPostedTask) {
  std::atomic<int> ran{0};
  {
    WorkerPool pool(3);
    EXPECT_EQ(pool.num_threads(), 3);
    for (int i = 0; i < 1000; ++i) pool.Post([&ran] { ++ran; });
  }  // the destructor stops: what is queued runs first
  EXPECT_EQ(ran.load(), 1000);
}

TEST(WorkerPool, OneThreadRunsInPostOrder) {
  std::vector<int> order;
  WorkerPool pool(1);
  for (int i = 0; i < 100; ++i) pool.Post([&order, i] { order.push_back(i); });
  pool.Stop();
  ASSERT_EQ(order.size(), 100u);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(order[static_cast<size_t>(i)], i);
}

TEST(WorkerPool, DefaultIsOneThreadPerCore) {
  WorkerPool pool(0);
  const int cores = static_cast<int>(std::thread::hardware_concurrency());
  EXPECT_EQ(pool.num_threads(), cores > 0 ? cores : 1);
  WorkerPool negative(-3);
  EXPECT_GE(negative.num_threads(), 1);
}

TEST(WorkerPool, ThreadsRunTasksConcurrently) {
  // Two tasks that each wait for the other: they finish only if both run at once.
  WorkerPool pool(2);
  std::mutex mutex;
  std::condition_variable cv;
  int arrived = 0;
  std::atomic<int> done{0};
  for (int t = 0; t < 2; ++t) {
    pool.Post([&] {
      std::unique_lock<std::mutex> lock(mutex);
      ++arrived;
      cv.notify_all();
      if (cv.wait_for(lock, std::chrono::seconds(10), [&] { return arrived == 2; })) ++done;
    });
  }
  pool.Stop();
  EXPECT_EQ(done.load(), 2);
}

TEST(WorkerPool, AfterStopTasksRunOnTheCallersThread) {
  WorkerPool pool(2);
  pool.Stop();
  pool.Stop();  // idempotent
  std::thread::id ran_on;
  pool.Post([&ran_on] { ran_on = std::this_thread::get_id(); });
  EXPECT_EQ(ran_on, std::this_thread::get_id());
}

TEST(WorkerPool, AThrowingTaskDoesNotStopItsThread) {
  std::atomic<int> ran{0};
  WorkerPool pool(1);
  pool.Post([] { throw std::runtime_error("a bug"); });
  pool.Post([] { throw 42; });
  pool.Post([&ran] { ++ran; });
  pool.Stop();
  EXPECT_EQ(ran.load(), 1);
}

TEST(WorkerPool, StopWaitsForTheRunningTask) {
  std::atomic<bool> finished{false};
  WorkerPool pool(1);
  pool.Post([&finished] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    finished = true;
  });
  pool.Stop();
  EXPECT_TRUE(finished.load());
}

TEST(CatchFaults, TurnsExceptionsIntoStatuses) {
  EXPECT_TRUE(CatchFaults("frame", [] { return Status::Ok(); }).ok());
  EXPECT_EQ(CatchFaults("frame", [] { return NotFound("x"); }).code(), StatusCode::kNotFound);
  const Status oom = CatchFaults("frame", []() -> Status { throw std::bad_alloc(); });
  EXPECT_EQ(oom.code(), StatusCode::kResourceExhausted);
  EXPECT_NE(oom.message().find("frame"), std::string::npos) << oom.message();
  const Status bug = CatchFaults("teach", []() -> Status { throw std::logic_error("boom"); });
  EXPECT_EQ(bug.code(), StatusCode::kInternal);
  EXPECT_NE(bug.message().find("boom"), std::string::npos) << bug.message();
  EXPECT_EQ(CatchFaults("teach", []() -> Status { throw 7; }).code(), StatusCode::kInternal);
}

}  // namespace
}  // namespace reacq::server
