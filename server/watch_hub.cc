#include "server/watch_hub.h"

namespace reacq::server {

void WatchHub::Add(const std::string& camera_id, WatchSubscriber* subscriber) {
  std::lock_guard<std::mutex> lock(mutex_);
  watchers_.emplace(camera_id, subscriber);
}

void WatchHub::Remove(const std::string& camera_id, WatchSubscriber* subscriber) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto [begin, end] = watchers_.equal_range(camera_id);
  for (auto it = begin; it != end; ++it) {
    if (it->second == subscriber) {
      watchers_.erase(it);
      return;
    }
  }
}

WatchHub::Interest WatchHub::InterestIn(const std::string& camera_id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  Interest interest;
  auto [begin, end] = watchers_.equal_range(camera_id);
  for (auto it = begin; it != end; ++it) {
    interest.any = true;
    interest.image = interest.image || it->second->wants_image();
  }
  return interest;
}

void WatchHub::Publish(const std::string& camera_id,
                       const std::shared_ptr<const Published>& published) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto [begin, end] = watchers_.equal_range(camera_id);
  for (auto it = begin; it != end; ++it) it->second->Offer(published);
}

void WatchHub::CloseAll() {
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& [camera, subscriber] : watchers_) subscriber->Close();
}

}  // namespace reacq::server
