#include "tests/server/test_util.h"

#include <grpcpp/generic/generic_stub.h>
#include <unistd.h>
#include <zlib.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace reacq::testing {

std::string SamplePath(const std::string& name) {
  return std::string(REACQ_SOURCE_DIR) + "/samples/" + name;
}

std::string ReadFileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

cv::Mat LoadSample(const std::string& name) {
  cv::Mat image = cv::imread(SamplePath(name), cv::IMREAD_COLOR);
  if (image.empty()) throw std::runtime_error("cannot decode " + SamplePath(name));
  return image;
}

std::string EncodePng(const cv::Mat& image) {
  std::vector<uchar> buffer;
  cv::imencode(".png", image, buffer);
  return std::string(buffer.begin(), buffer.end());
}

std::string EncodeJpeg(const cv::Mat& image, int quality) {
  std::vector<uchar> buffer;
  cv::imencode(".jpg", image, buffer, {cv::IMWRITE_JPEG_QUALITY, quality});
  return std::string(buffer.begin(), buffer.end());
}

namespace {

void PutLe16(std::string* s, uint32_t v) {
  s->push_back(static_cast<char>(v & 0xff));
  s->push_back(static_cast<char>((v >> 8) & 0xff));
}
void PutLe32(std::string* s, uint32_t v) {
  PutLe16(s, v & 0xffff);
  PutLe16(s, v >> 16);
}
void PutBe32At(std::string* s, size_t at, uint32_t v) {
  for (int k = 0; k < 4; ++k)
    (*s)[at + static_cast<size_t>(k)] = static_cast<char>(v >> (24 - 8 * k));
}

uint32_t Crc32(const std::string& s, size_t at, size_t n) {
  uint32_t c = 0xffffffffu;
  for (size_t i = at; i < at + n; ++i) {
    c ^= static_cast<unsigned char>(s[i]);
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xedb88320u ^ (c >> 1) : c >> 1;
  }
  return c ^ 0xffffffffu;
}

}  // namespace

std::string TiffBomb(int width, int height) {
  constexpr int kRowsPerStrip = 100;
  const int strips = (height + kRowsPerStrip - 1) / kRowsPerStrip;
  const std::vector<unsigned char> zeros(static_cast<size_t>(width) * kRowsPerStrip, 0);
  uLongf packed_size = compressBound(static_cast<uLong>(zeros.size()));
  std::vector<unsigned char> packed(packed_size);
  if (compress2(packed.data(), &packed_size, zeros.data(), static_cast<uLong>(zeros.size()), 9) !=
      Z_OK) {
    throw std::runtime_error("zlib failed");
  }
  // Header, IFD of 9 entries, strip offset and byte count arrays, then the strips (all alike).
  const uint32_t ifd_size = 2 + 9 * 12 + 4;
  const uint32_t offsets_at = 8 + ifd_size;
  const uint32_t counts_at = offsets_at + 4 * static_cast<uint32_t>(strips);
  const uint32_t data_at = counts_at + 4 * static_cast<uint32_t>(strips);
  std::string s = std::string("II*\0", 4);
  PutLe32(&s, 8);
  PutLe16(&s, 9);
  auto entry = [&](uint16_t tag, uint16_t type, uint32_t count, uint32_t value) {
    PutLe16(&s, tag);
    PutLe16(&s, type);
    PutLe32(&s, count);
    if (type == 3 && count == 1) {
      PutLe16(&s, value);
      PutLe16(&s, 0);
    } else {
      PutLe32(&s, value);
    }
  };
  entry(256, 4, 1, static_cast<uint32_t>(width));            // ImageWidth
  entry(257, 4, 1, static_cast<uint32_t>(height));           // ImageLength
  entry(258, 3, 1, 8);                                       // BitsPerSample
  entry(259, 3, 1, 8);                                       // Compression: deflate
  entry(262, 3, 1, 1);                                       // Photometric: black is zero
  entry(273, 4, static_cast<uint32_t>(strips), offsets_at);  // StripOffsets
  entry(277, 3, 1, 1);                                       // SamplesPerPixel
  entry(278, 4, 1, kRowsPerStrip);                           // RowsPerStrip
  entry(279, 4, static_cast<uint32_t>(strips), counts_at);   // StripByteCounts
  PutLe32(&s, 0);                                            // no next IFD
  for (int i = 0; i < strips; ++i) PutLe32(&s, data_at + static_cast<uint32_t>(i * packed_size));
  for (int i = 0; i < strips; ++i) PutLe32(&s, static_cast<uint32_t>(packed_size));
  for (int i = 0; i < strips; ++i)
    s.append(reinterpret_cast<const char*>(packed.data()), packed_size);
  return s;
}

std::string WebpBomb(int width, int height) {
  // VP8L bit stream, least significant bit first.
  std::vector<bool> bits;
  auto put = [&](uint32_t value, int n) {
    for (int k = 0; k < n; ++k) bits.push_back((value >> k) & 1);
  };
  put(0x2f, 8);                                // signature
  put(static_cast<uint32_t>(width - 1), 14);   // image width - 1
  put(static_cast<uint32_t>(height - 1), 14);  // image height - 1
  put(0, 1);                                   // alpha is not used
  put(0, 3);                                   // version 0
  put(0, 1);                                   // no transform
  put(0, 1);                                   // no colour cache
  put(0, 1);                                   // no meta prefix codes
  for (int code = 0; code < 5; ++code) {       // green, red, blue, alpha, distance
    put(1, 1);                                 // simple code
    put(0, 1);                                 // one symbol
    put(0, 1);                                 // symbol coded on 1 bit
    put(0, 1);                                 // symbol 0
  }
  std::string data((bits.size() + 7) / 8 + 8, '\0');  // zero padding after the stream
  for (size_t i = 0; i < bits.size(); ++i) {
    if (bits[i]) data[i / 8] = static_cast<char>(data[i / 8] | (1 << (i % 8)));
  }
  if (data.size() % 2) data.push_back('\0');
  std::string s = "RIFF";
  PutLe32(&s, static_cast<uint32_t>(4 + 8 + data.size()));
  s += "WEBPVP8L";
  PutLe32(&s, static_cast<uint32_t>(data.size()));
  s += data;
  return s;
}

std::string JpegWithFrameSize(int width, int height) {
  std::string s = EncodeJpeg(cv::Mat(16, 16, CV_8UC3, cv::Scalar(40, 90, 200)));
  for (size_t i = 2; i + 9 < s.size();) {
    const auto marker = static_cast<unsigned char>(s[i + 1]);
    const size_t length =
        (static_cast<unsigned char>(s[i + 2]) << 8) | static_cast<unsigned char>(s[i + 3]);
    if (marker == 0xc0) {
      s[i + 5] = static_cast<char>(height >> 8);
      s[i + 6] = static_cast<char>(height & 0xff);
      s[i + 7] = static_cast<char>(width >> 8);
      s[i + 8] = static_cast<char>(width & 0xff);
      return s;
    }
    i += 2 + length;
  }
  throw std::runtime_error("no SOF0 in the encoded JPEG");
}

std::string PngWithHeaderSize(uint32_t width, uint32_t height, bool fix_crc) {
  std::string s = EncodePng(cv::Mat(16, 16, CV_8UC3, cv::Scalar(40, 90, 200)));
  PutBe32At(&s, 16, width);
  PutBe32At(&s, 20, height);
  if (fix_crc) PutBe32At(&s, 29, Crc32(s, 12, 17));
  return s;
}

namespace {

int64_t StatusKb(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string prefix = std::string(key) + ":";
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) == 0) return std::stoll(line.substr(prefix.size()));
  }
  return -1;
}

}  // namespace

void ResetPeakRss() {
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
}
int64_t PeakRssBytes() { return StatusKb("VmHWM") * 1024; }
int64_t CurrentRssBytes() { return StatusKb("VmRSS") * 1024; }

Polygon BoxGesture() { return {{4, 4}, {319, 4}, {319, 218}, {4, 218}}; }

SyntheticFrame WarpedBox(double scale, double angle_deg, double cx, double cy, int width,
                         int height, uint64_t seed) {
  const cv::Mat box = LoadSample("box.png");
  // Clutter: seeded noise, blurred so that it holds few strong keypoints, plus some shapes.
  cv::Mat frame(height, width, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(frame, cv::RNG::UNIFORM, 60, 200);
  cv::GaussianBlur(frame, frame, cv::Size(0, 0), 3.0);
  for (int i = 0; i < 12; ++i) {
    cv::circle(frame, {rng.uniform(0, width), rng.uniform(0, height)}, rng.uniform(5, 30),
               cv::Scalar(rng.uniform(0, 255), rng.uniform(0, 255), rng.uniform(0, 255)), -1);
  }
  cv::Mat a = cv::getRotationMatrix2D({box.cols / 2.0f, box.rows / 2.0f}, angle_deg, scale);
  a.at<double>(0, 2) += cx - box.cols / 2.0;
  a.at<double>(1, 2) += cy - box.rows / 2.0;
  cv::Mat warped(height, width, CV_8UC3);
  cv::Mat mask(height, width, CV_8U);
  cv::warpAffine(box, warped, a, frame.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::warpAffine(cv::Mat(box.size(), CV_8U, cv::Scalar(255)), mask, a, frame.size(),
                 cv::INTER_NEAREST, cv::BORDER_CONSTANT);
  warped.copyTo(frame, mask);
  SyntheticFrame out;
  out.image = frame;
  for (const cv::Point2d& p : BoxGesture()) {
    out.box_polygon.emplace_back(
        a.at<double>(0, 0) * p.x + a.at<double>(0, 1) * p.y + a.at<double>(0, 2),
        a.at<double>(1, 0) * p.x + a.at<double>(1, 1) * p.y + a.at<double>(1, 2));
  }
  return out;
}

double MaxCornerError(const Polygon& a, const Polygon& b) {
  if (a.size() != b.size()) return std::numeric_limits<double>::infinity();
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, cv::norm(a[i] - b[i]));
  return worst;
}

TempDir::TempDir() {
  std::string pattern = (std::filesystem::temp_directory_path() / "reacq-test-XXXXXX").string();
  if (mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
  path_ = pattern;
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

Status RecordingStore::InsertObject(const Object& object) {
  Status s = inner_.InsertObject(object);
  if (s.ok()) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++objects_;
    for (const View& v : object.views) views_.emplace_back(object.id, v.id);
  }
  return s;
}

Status RecordingStore::InsertView(int64_t object_id, const View& view) {
  Status s = inner_.InsertView(object_id, view);
  if (s.ok()) {
    std::lock_guard<std::mutex> lock(mutex_);
    views_.emplace_back(object_id, view.id);
  }
  return s;
}

Status RecordingStore::ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id) {
  Status s = inner_.ReplaceView(object_id, view, replaced_view_id);
  if (s.ok()) {
    std::lock_guard<std::mutex> lock(mutex_);
    views_.emplace_back(object_id, view.id);
  }
  return s;
}

bool RecordingStore::HasView(int64_t object_id, int64_t view_id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& [o, v] : views_) {
    if (o == object_id && v == view_id) return true;
  }
  return false;
}

int RecordingStore::num_objects_inserted() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return objects_;
}

server::ServerOptions TestServerOptions() {
  server::ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.limits.workers = 2;
  options.shutdown_grace_s = 1.0;
  return options;
}

std::unique_ptr<TestServer> TestServer::Start(const server::ServerOptions& options,
                                              ObjectStore* store) {
  // scripts/sanitize.sh tsan: OpenCV's loops on the calling thread. On TBB's workers
  // (uninstrumented) their reads of engine memory are joined by TBB's own synchronisation, which
  // TSan cannot see, and the reads' stacks are often lost, so that no suppression can match them.
  if (const char* serial = std::getenv("REACQ_TEST_SERIAL_OPENCV"); serial && *serial == '1') {
    cv::setNumThreads(0);
  }
  auto started = server::ReacqServer::Start(options, store);
  if (!started.ok()) throw std::runtime_error("server start: " + started.status().ToString());
  auto t = std::make_unique<TestServer>();
  t->server = std::move(*started);
  t->address = t->server->address();
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(64 * 1024 * 1024);
  t->channel = grpc::CreateCustomChannel(t->address, grpc::InsecureChannelCredentials(), arguments);
  t->stub = v1::Reacquisition::NewStub(t->channel);
  return t;
}

double DeadlineScale() {
  static const double scale = [] {
    const char* s = std::getenv("REACQ_TEST_DEADLINE_SCALE");
    const double v = s ? std::atof(s) : 1.0;
    return v >= 1.0 ? v : 1.0;
  }();
  return scale;
}

std::unique_ptr<grpc::ClientContext> ContextWithDeadline(double seconds) {
  seconds *= DeadlineScale();
  auto context = std::make_unique<grpc::ClientContext>();
  context->set_deadline(std::chrono::system_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000)));
  return context;
}

void SetGesture(const Polygon& polygon, v1::Polygon* out) {
  out->clear_points();
  for (const cv::Point2d& p : polygon) {
    v1::Point2* q = out->add_points();
    q->set_x(p.x);
    q->set_y(p.y);
  }
}

v1::TeachRequest TeachRequestFor(const std::string& image_bytes, const Polygon& gesture,
                                 const std::string& name, const std::string& camera) {
  v1::TeachRequest request;
  request.mutable_frame()->set_camera_id(camera);
  request.mutable_frame()->mutable_image()->set_encoded(image_bytes);
  SetGesture(gesture, request.mutable_gesture());
  request.set_name(name);
  return request;
}

v1::DetectRequest DetectRequestFor(const std::string& image_bytes, uint64_t sequence,
                                   const std::string& camera) {
  v1::DetectRequest request;
  request.mutable_frame()->set_camera_id(camera);
  request.mutable_frame()->set_sequence(sequence);
  request.mutable_frame()->mutable_image()->set_encoded(image_bytes);
  return request;
}

Polygon FromProto(const v1::Polygon& polygon) {
  Polygon out;
  for (const v1::Point2& p : polygon.points()) out.emplace_back(p.x(), p.y());
  return out;
}

bool WaitFor(const std::function<bool()>& predicate, double timeout_s) {
  timeout_s *= DeadlineScale();
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
  while (std::chrono::steady_clock::now() < deadline) {
    if (predicate()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return predicate();
}

// Calls grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo with one serialised
// request and returns the serialised response (the reflection messages are not linked here).
std::string ReflectionCall(const std::shared_ptr<grpc::Channel>& channel,
                           const std::string& request) {
  grpc::GenericStub stub(channel);
  grpc::CompletionQueue cq;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  auto call = stub.PrepareCall(
      &context, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  void* tag = nullptr;
  bool ok = false;
  auto step = [&](intptr_t expected) {
    return cq.Next(&tag, &ok) && reinterpret_cast<intptr_t>(tag) == expected && ok;
  };
  call->StartCall(reinterpret_cast<void*>(1));
  if (!step(1)) return "";
  grpc::Slice slice(request);
  grpc::ByteBuffer out(&slice, 1);
  call->Write(out, reinterpret_cast<void*>(2));
  step(2);
  call->WritesDone(reinterpret_cast<void*>(3));
  step(3);
  grpc::ByteBuffer in;
  call->Read(&in, reinterpret_cast<void*>(4));
  const bool got = step(4);
  grpc::Status status;
  call->Finish(&status, reinterpret_cast<void*>(5));
  step(5);
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  if (!status.ok() || !got) return "";
  std::vector<grpc::Slice> slices;
  if (!in.Dump(&slices).ok()) return "";
  std::string bytes;
  for (const grpc::Slice& s : slices)
    bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  return bytes;
}

}  // namespace reacq::testing
