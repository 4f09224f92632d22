#include "server/frame_cache.h"

#include <utility>

namespace reacq::server {

FrameCache::FrameCache(int per_camera, int64_t max_bytes)
    : per_camera_(per_camera), max_bytes_(max_bytes) {}

void FrameCache::Put(uint64_t frame_id, uint64_t sequence, std::shared_ptr<const Frame> frame) {
  if (per_camera_ <= 0 || frame == nullptr) return;
  Entry e;
  e.frame_id = frame_id;
  e.sequence = sequence;
  e.bytes = static_cast<int64_t>(frame->image.total() * frame->image.elemSize());
  if (e.bytes > max_bytes_) return;  // would evict everything else and still not fit
  const std::string camera = frame->camera_id;
  e.frame = std::move(frame);
  std::lock_guard<std::mutex> lock(mutex_);
  std::deque<Entry>& frames = cameras_[camera];
  bytes_ += e.bytes;
  ++count_;
  frames.push_back(std::move(e));
  while (static_cast<int>(frames.size()) > per_camera_) {
    bytes_ -= frames.front().bytes;
    --count_;
    frames.pop_front();
  }
  EvictLocked();
}

void FrameCache::EvictLocked() {
  // Over the byte budget: drop the oldest frame (lowest id) of any camera.
  while (bytes_ > max_bytes_) {
    auto oldest = cameras_.end();
    for (auto it = cameras_.begin(); it != cameras_.end(); ++it) {
      if (it->second.empty()) continue;
      if (oldest == cameras_.end() ||
          it->second.front().frame_id < oldest->second.front().frame_id) {
        oldest = it;
      }
    }
    if (oldest == cameras_.end()) break;
    bytes_ -= oldest->second.front().bytes;
    --count_;
    oldest->second.pop_front();
    if (oldest->second.empty()) cameras_.erase(oldest);
  }
}

StatusOr<std::shared_ptr<const Frame>> FrameCache::Find(const std::string& camera_id,
                                                        const FrameSelector& selector) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = cameras_.find(camera_id);
  if (it == cameras_.end() || it->second.empty()) {
    return NotFound("no recent frame of camera '" + camera_id +
                    "' is held (frames are kept after a Detect stream processed them; this "
                    "server keeps " +
                    std::to_string(per_camera_) + " per camera)");
  }
  const std::deque<Entry>& frames = it->second;
  if (selector.kind == FrameSelector::Kind::kLatest) return frames.back().frame;
  for (auto f = frames.rbegin(); f != frames.rend(); ++f) {
    switch (selector.kind) {
      case FrameSelector::Kind::kFrameId:
        if (f->frame_id == static_cast<uint64_t>(selector.value)) return f->frame;
        break;
      case FrameSelector::Kind::kSequence:
        if (f->sequence == static_cast<uint64_t>(selector.value)) return f->frame;
        break;
      case FrameSelector::Kind::kTimestamp:
        if (f->frame->timestamp_ns == selector.value) return f->frame;
        break;
      case FrameSelector::Kind::kLatest:
        break;
    }
  }
  const char* what = selector.kind == FrameSelector::Kind::kFrameId    ? "frame_id"
                     : selector.kind == FrameSelector::Kind::kSequence ? "sequence"
                                                                       : "timestamp_ns";
  auto value_of = [&](const Entry& e) -> std::string {
    switch (selector.kind) {
      case FrameSelector::Kind::kFrameId:
        return std::to_string(e.frame_id);
      case FrameSelector::Kind::kSequence:
        return std::to_string(e.sequence);
      default:
        return std::to_string(e.frame->timestamp_ns);
    }
  };
  return NotFound("camera '" + camera_id + "' has no recent frame with " + what + " " +
                  std::to_string(selector.value) + " (it holds " + std::to_string(frames.size()) +
                  " frame(s), " + what + " " + value_of(frames.front()) + " to " +
                  value_of(frames.back()) + ")");
}

int64_t FrameCache::bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return bytes_;
}

int FrameCache::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return count_;
}

}  // namespace reacq::server
