// A fixed set of threads running posted tasks in FIFO order: where frames are decoded and
// matched, off gRPC's own threads (callback reactions must not block). Streams post one task
// per frame, so streams with frames waiting take turns (round robin across cameras).
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/common/status.h"

namespace reacq::server {

// Runs `fn` and turns an exception escaping it into the status of that call: std::bad_alloc is
// RESOURCE_EXHAUSTED (an allocation failed: a retry or a smaller frame may work), any other
// exception INTERNAL. `what` names the call in the message ("frame", "teach").
Status CatchFaults(const std::string& what, const std::function<Status()>& fn);

class WorkerPool {
 public:
  // `num_threads` <= 0: one per hardware thread.
  explicit WorkerPool(int num_threads);
  ~WorkerPool();  // Stop()
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  // Tasks posted after Stop() are run on the caller's thread, so that a stream is never left
  // waiting for a task that will not run. Tasks are expected to report their own failures
  // (CatchFaults); an exception that still escapes one is logged and the thread goes on, never
  // std::terminate.
  void Post(std::function<void()> task);
  // Runs what is queued, then joins the threads. Idempotent.
  void Stop();
  int num_threads() const { return static_cast<int>(threads_.size()); }

 private:
  void Run();

  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> tasks_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace reacq::server
