#include "server/worker_pool.h"

#include <spdlog/spdlog.h>

#include <exception>
#include <new>
#include <utility>

namespace reacq::server {

Status CatchFaults(const std::string& what, const std::function<Status()>& fn) {
  try {
    return fn();
  } catch (const std::bad_alloc& e) {
    spdlog::error("{}: out of memory: {}", what, e.what());
    return ResourceExhausted(what + ": the server ran out of memory (" + e.what() +
                             "); retry later or send a smaller image");
  } catch (const std::exception& e) {
    spdlog::error("{}: unexpected exception: {}", what, e.what());
    return Internal(what + ": internal error: " + e.what());
  } catch (...) {
    spdlog::error("{}: unexpected exception of unknown type", what);
    return Internal(what + ": internal error (unknown exception)");
  }
}

WorkerPool::WorkerPool(int num_threads) {
  if (num_threads <= 0) num_threads = static_cast<int>(std::thread::hardware_concurrency());
  if (num_threads <= 0) num_threads = 1;
  threads_.reserve(static_cast<size_t>(num_threads));
  for (int i = 0; i < num_threads; ++i) threads_.emplace_back([this] { Run(); });
}

WorkerPool::~WorkerPool() { Stop(); }

void WorkerPool::Post(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!stopping_) {
      tasks_.push_back(std::move(task));
      wake_.notify_one();
      return;
    }
  }
  task();
}

void WorkerPool::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_) return;
    stopping_ = true;
  }
  wake_.notify_all();
  for (std::thread& t : threads_) t.join();
}

void WorkerPool::Run() {
  for (;;) {
    std::function<void()> task;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [this] { return stopping_ || !tasks_.empty(); });
      if (tasks_.empty()) return;  // stopping, nothing left
      task = std::move(tasks_.front());
      tasks_.pop_front();
    }
    try {
      task();
    } catch (const std::exception& e) {
      spdlog::error("worker: a task threw (a bug: tasks report their own errors): {}", e.what());
    } catch (...) {
      spdlog::error("worker: a task threw an exception of unknown type");
    }
  }
}

}  // namespace reacq::server
