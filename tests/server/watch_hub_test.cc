// server/watch_hub.h: who watches which camera, and the fan-out of processed frames.
#include "server/watch_hub.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace reacq::server {
namespace {

class FakeSubscriber : public WatchSubscriber {
 public:
  explicit FakeSubscriber(bool image) : image_(image) {}
  bool wants_image() const override { return image_; }
  void Offer(const std::shared_ptr<const Published>& published) override {
    std::lock_guard<std::mutex> lock(mutex_);
    offers_.push_back(published);
  }
  void Close() override { ++closes_; }

  size_t offers() {
    std::lock_guard<std::mutex> lock(mutex_);
    return offers_.size();
  }
  std::shared_ptr<const Published> last() {
    std::lock_guard<std::mutex> lock(mutex_);
    return offers_.empty() ? nullptr : offers_.back();
  }
  int closes() const { return closes_.load(); }

 private:
  const bool image_;
  std::mutex mutex_;
  std::vector<std::shared_ptr<const Published>> offers_;
  std::atomic<int> closes_{0};
};

std::shared_ptr<const Published> Frame(uint64_t id) {
  auto p = std::make_shared<Published>();
  p->result.set_frame_id(id);
  return p;
}

TEST(WatchHub, InterestSaysWhetherAnyoneWatchesAndWantsTheImage) {
  WatchHub hub;
  EXPECT_FALSE(hub.InterestIn("front").any);
  FakeSubscriber results_only(false), with_image(true);
  hub.Add("front", &results_only);
  EXPECT_TRUE(hub.InterestIn("front").any);
  EXPECT_FALSE(hub.InterestIn("front").image);  // no JPEG to encode
  EXPECT_FALSE(hub.InterestIn("back").any);
  hub.Add("front", &with_image);
  EXPECT_TRUE(hub.InterestIn("front").image);
  hub.Remove("front", &with_image);
  EXPECT_FALSE(hub.InterestIn("front").image);
  hub.Remove("front", &results_only);
  EXPECT_FALSE(hub.InterestIn("front").any);
}

TEST(WatchHub, PublishReachesEverySubscriberOfThatCameraOnly) {
  WatchHub hub;
  FakeSubscriber a(true), b(false), other(true);
  hub.Add("front", &a);
  hub.Add("front", &b);
  hub.Add("back", &other);
  const auto frame = Frame(7);
  hub.Publish("front", frame);
  EXPECT_EQ(a.offers(), 1u);
  EXPECT_EQ(b.offers(), 1u);
  EXPECT_EQ(a.last(), frame);  // shared, not copied
  EXPECT_EQ(other.offers(), 0u);
  hub.Publish("nobody", Frame(8));
  EXPECT_EQ(a.offers() + b.offers() + other.offers(), 2u);
}

TEST(WatchHub, RemovedSubscribersGetNothingMore) {
  WatchHub hub;
  FakeSubscriber a(false), b(false);
  hub.Add("front", &a);
  hub.Add("front", &b);
  hub.Remove("front", &a);
  hub.Remove("front", &a);  // twice: nothing
  hub.Remove("back", &b);   // another camera: nothing
  hub.Publish("front", Frame(1));
  EXPECT_EQ(a.offers(), 0u);
  EXPECT_EQ(b.offers(), 1u);
}

TEST(WatchHub, CloseAllClosesEverySubscriber) {
  WatchHub hub;
  FakeSubscriber a(false), b(true), c(true);
  hub.Add("front", &a);
  hub.Add("front", &b);
  hub.Add("back", &c);
  hub.CloseAll();
  EXPECT_EQ(a.closes(), 1);
  EXPECT_EQ(b.closes(), 1);
  EXPECT_EQ(c.closes(), 1);
}

// Once Remove has returned, no Offer reaches the subscriber (a reactor deletes itself right
// after removing itself), even while another thread publishes.
TEST(WatchHub, NoOfferAfterRemoveReturnsUnderConcurrentPublishing) {
  WatchHub hub;
  std::atomic<bool> stop{false};
  std::thread publisher([&] {
    uint64_t id = 0;
    while (!stop) hub.Publish("front", Frame(++id));
  });
  for (int round = 0; round < 200; ++round) {
    auto subscriber = std::make_unique<FakeSubscriber>(false);
    hub.Add("front", subscriber.get());
    std::this_thread::yield();
    hub.Remove("front", subscriber.get());
    const size_t offers = subscriber->offers();
    std::this_thread::sleep_for(std::chrono::microseconds(200));
    ASSERT_EQ(subscriber->offers(), offers) << "round " << round;
  }
  stop = true;
  publisher.join();
}

}  // namespace
}  // namespace reacq::server
