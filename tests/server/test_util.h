// Helpers of the server tests: sample images, synthetic frames with a known ground truth (the
// box of samples/box.png warped by a known homography over seeded clutter), temporary
// directories, an in-process server on port 0 with a real stub, and a recording store.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/geometry/polygon.h"
#include "core/store/object_store.h"
#include "reacq/v1/reacq.grpc.pb.h"
#include "server/server.h"

namespace reacq::testing {

std::string SamplePath(const std::string& name);  // samples/<name>
std::string ReadFileBytes(const std::string& path);
cv::Mat LoadSample(const std::string& name);  // BGR
std::string EncodePng(const cv::Mat& image);
std::string EncodeJpeg(const cv::Mat& image, int quality = 90);

// Hostile images (issue 12), each a few hundred KB or less:
// a 20000x20000 8-bit grey TIFF of deflate-compressed zeros (0.4 GB decoded, 1.2 GB as BGR);
std::string TiffBomb(int width = 20000, int height = 20000);
// a complete lossless WebP (VP8L) of one colour whose prefix codes have one symbol each, so
// every pixel costs 0 bits: ~40 bytes that decode to width x height (at most 16384);
std::string WebpBomb(int width = 16000, int height = 16000);
// a real JPEG whose frame header (SOF0) is patched to say width x height;
std::string JpegWithFrameSize(int width, int height);
// a real 16x16 PNG whose IHDR (with its CRC recomputed unless `fix_crc` is false) says
// width x height.
std::string PngWithHeaderSize(uint32_t width, uint32_t height, bool fix_crc = true);
// Peak resident memory of this process since the last ResetPeakRss(), bytes (VmHWM).
void ResetPeakRss();
int64_t PeakRssBytes();
int64_t CurrentRssBytes();

// The teach gesture used on box.png: a few px inside the border.
Polygon BoxGesture();

struct SyntheticFrame {
  cv::Mat image;
  Polygon box_polygon;  // BoxGesture() mapped into the frame (ground truth)
};
// box.png scaled by `scale`, rotated by `angle_deg` about its centre and placed with its centre
// at (cx, cy) on a `width` x `height` frame of seeded clutter.
SyntheticFrame WarpedBox(double scale, double angle_deg, double cx, double cy, int width = 480,
                         int height = 360, uint64_t seed = 1);
// Largest distance between corresponding vertices, px (infinity when sizes differ).
double MaxCornerError(const Polygon& a, const Polygon& b);

class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::string& path() const { return path_; }
  std::string File(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

// An ObjectStore that forwards to a MemoryObjectStore and records which views were inserted,
// so that tests can check a view was stored before the response that reports it.
class RecordingStore : public ObjectStore {
 public:
  StatusOr<std::vector<Object>> LoadAll() override { return inner_.LoadAll(); }
  Status InsertObject(const Object& object) override;
  Status InsertView(int64_t object_id, const View& view) override;
  Status DeleteView(int64_t object_id, int64_t view_id) override {
    return inner_.DeleteView(object_id, view_id);
  }
  Status ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id) override;
  StatusOr<int64_t> NextObjectId() override { return inner_.NextObjectId(); }
  Status DeleteObject(int64_t object_id) override { return inner_.DeleteObject(object_id); }
  Status RenameObject(int64_t object_id, const std::string& new_name) override {
    return inner_.RenameObject(object_id, new_name);
  }
  Status UpdateLastSeen(int64_t object_id, const LastSeen& last_seen,
                        const std::optional<WorldEstimate>& world) override {
    return inner_.UpdateLastSeen(object_id, last_seen, world);
  }
  bool HasView(int64_t object_id, int64_t view_id) const;
  int num_objects_inserted() const;

 private:
  MemoryObjectStore inner_;
  mutable std::mutex mutex_;
  std::vector<std::pair<int64_t, int64_t>> views_;
  int objects_ = 0;
};

// Options for tests: loopback port 0, two workers.
server::ServerOptions TestServerOptions();

// A started server and a stub connected to it.
struct TestServer {
  static std::unique_ptr<TestServer> Start(const server::ServerOptions& options,
                                           ObjectStore* store);
  std::unique_ptr<server::ReacqServer> server;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::Reacquisition::Stub> stub;
  std::string address;
};

// The factor on the tests' time bounds (deadlines, WaitFor): $REACQ_TEST_DEADLINE_SCALE, >= 1,
// which scripts/sanitize.sh sets (everything is several times slower under a sanitizer). These
// bound a hung test; they are not what the tests check.
double DeadlineScale();
// A context whose deadline is `seconds` x DeadlineScale() from now.
std::unique_ptr<grpc::ClientContext> ContextWithDeadline(double seconds = 60.0);

// Request builders.
void SetGesture(const Polygon& polygon, v1::Polygon* out);
v1::TeachRequest TeachRequestFor(const std::string& image_bytes, const Polygon& gesture,
                                 const std::string& name, const std::string& camera = "");
v1::DetectRequest DetectRequestFor(const std::string& image_bytes, uint64_t sequence,
                                   const std::string& camera = "");
Polygon FromProto(const v1::Polygon& polygon);

// Calls grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo with one serialised
// ServerReflectionRequest and returns the serialised response ("" on failure); the reflection
// messages are not linked into the tests, so requests are written as bytes.
std::string ReflectionCall(const std::shared_ptr<grpc::Channel>& channel,
                           const std::string& request);

// Waits (up to `timeout_s`) until `predicate` holds; returns whether it did.
// (timeout_s x DeadlineScale())
bool WaitFor(const std::function<bool()>& predicate, double timeout_s = 10.0);

}  // namespace reacq::testing
