#include "tests/server/test_util.h"

#include <grpcpp/generic/generic_stub.h>
#include <unistd.h>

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

std::unique_ptr<grpc::ClientContext> ContextWithDeadline(double seconds) {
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
