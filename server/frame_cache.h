// The last few processed frames of each camera, decoded, so that Teach can refer to a frame a
// client was shown (FrameRef: camera + frame id, sequence number or timestamp) instead of
// uploading it again. Bounded per camera (count) and overall (bytes of pixels); the oldest
// frames go first.
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "core/common/status.h"
#include "core/engine/reacquirer.h"

namespace reacq::server {

struct FrameSelector {
  enum class Kind { kLatest, kFrameId, kSequence, kTimestamp };
  Kind kind = Kind::kLatest;
  int64_t value = 0;  // unused for kLatest
};

class FrameCache {
 public:
  // `per_camera` = 0 disables the cache (every lookup is NOT_FOUND).
  FrameCache(int per_camera, int64_t max_bytes);

  void Put(uint64_t frame_id, uint64_t sequence, std::shared_ptr<const Frame> frame);
  // NOT_FOUND, saying which frames are held, when nothing matches.
  StatusOr<std::shared_ptr<const Frame>> Find(const std::string& camera_id,
                                              const FrameSelector& selector) const;
  int64_t bytes() const;
  int size() const;

 private:
  struct Entry {
    uint64_t frame_id = 0;
    uint64_t sequence = 0;
    int64_t bytes = 0;
    std::shared_ptr<const Frame> frame;
  };
  void EvictLocked();

  const int per_camera_;
  const int64_t max_bytes_;
  mutable std::mutex mutex_;
  std::map<std::string, std::deque<Entry>> cameras_;
  int64_t bytes_ = 0;
  int count_ = 0;
};

}  // namespace reacq::server
