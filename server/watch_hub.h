// The watch hub: who watches which camera, and the fan-out of each processed frame to them
// (latest wins: a subscriber keeps only the newest frame it has not sent yet). The Watch
// reactor is a subscriber (server/watch_reactor.cc); the tests use their own
// (tests/server/watch_hub_test.cc).
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "reacq/v1/reacq.pb.h"

namespace reacq::server {

// A processed frame as the Watch streams of its camera see it.
struct Published {
  v1::DetectResponse result;
  std::string jpeg;  // empty when no watcher wants the image
};

// What the hub calls on a subscriber, always with the hub's lock held (so a subscriber must not
// call back into the hub from these).
class WatchSubscriber {
 public:
  virtual ~WatchSubscriber() = default;
  virtual bool wants_image() const = 0;
  // A newly processed frame of the subscribed camera.
  virtual void Offer(const std::shared_ptr<const Published>& published) = 0;
  // The server is shutting down: finish.
  virtual void Close() = 0;
};

// Who watches which camera. Publish and CloseAll call into reactors with the hub's lock held;
// a reactor removes itself (OnDone) under the same lock, so it cannot disappear meanwhile.
// gRPC never runs a reaction inline from StartWrite/Finish (application reactors are not
// inlineable), so holding the lock across those calls cannot deadlock.
class WatchHub {
 public:
  struct Interest {
    bool any = false;
    bool image = false;
  };
  void Add(const std::string& camera_id, WatchSubscriber* subscriber);
  void Remove(const std::string& camera_id, WatchSubscriber* subscriber);
  Interest InterestIn(const std::string& camera_id) const;
  void Publish(const std::string& camera_id, const std::shared_ptr<const Published>& published);
  void CloseAll();

 private:
  mutable std::mutex mutex_;
  std::multimap<std::string, WatchSubscriber*> watchers_;
};

}  // namespace reacq::server
