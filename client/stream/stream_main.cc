// reacq-stream: streams camera frames to a reacq-server's Detect stream and prints the
// detections as they arrive; optionally writes the frames with the reconstituted gestures
// drawn and labelled (--annotate).
#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <csignal>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>

#include "client/common/channel.h"
#include "client/common/json.h"
#include "client/common/status.h"
#include "client/stream/source.h"
#include "core/common/flags.h"
#include "core/camera/camera.h"
#include "core/common/clock.h"
#include "core/viz/annotate.h"
#include "reacq/v1/reacq.grpc.pb.h"

namespace reacq::stream {
namespace {

namespace pb = ::reacq::v1;
namespace fs = std::filesystem;
using nlohmann::json;

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

void PrintUsage(std::ostream& out) {
  out << R"(Usage: reacq-stream [options] SOURCE
Streams frames to a reacq-server (its Detect stream, JPEG-encoded) and prints the detections of
the taught objects as they arrive.

SOURCE is one of
  a video file              recording.mp4
  a folder of images        frames/            (image files, sorted by name)
  a glob of images          'frames/*.jpg'     (quote it so the shell leaves it alone)
  an image file             shot.png
  a camera device           /dev/video0, or its index: 0
  a network stream          rtsp://host/stream, http://host/video.mjpg

Options:
  --server ADDR        the server (default 127.0.0.1:50051)
  --camera-id ID       this camera's id (default "default"); run one streamer per camera, each
                       with its own id, against one server: the objects are shared
  --fps F              send at most F frames per second (e.g. 2 for the paper's robot); default:
                       as fast as the server processes them
  --loop               start again at the end of a file source
  --start N            first frame to send (1-based, default 1)
  --step K             send every K-th frame from --start (default 1)
  --max-frames N       stop after sending N frames (default: no limit)
  --in-flight N        frames sent and not yet answered, at most (default 1 for files, so every
                       frame is processed; 2 for live sources, whose stale frames the server drops)
  --pose-csv FILE      robot pose per frame: rows "timestamp,x,y,z,roll,pitch,yaw" (s, m, rad),
                       optional header; a header starting with "frame" keys rows by frame number.
                       Timestamps < 1e9 are seconds from the source's start, else Unix seconds
  --pose-max-gap S     a pose further than S seconds from the frame is not used (default 0.5)
  --calibration FILE   camera calibration, OpenCV YAML/XML with camera_matrix and
                       distortion_coefficients; registered for the camera before streaming
  --jpeg-quality Q     1..100 (default 90)
  --json               one JSON object per processed frame on standard output (the form of
                       reacqctl detect --json, plus source_frame and source_name)
  --quiet              print only the summary
  --annotate OUT       write the processed frames with the detections drawn and named: a video
                       when OUT ends in .mp4/.avi/.mkv, else a folder of JPEG files (named
                       after the source images, or by frame number)
  --timeout S          seconds to wait for the server to accept the connection (default 10)
)" << client::ChannelFlagsHelp()
      << R"(  -h, --help           this help

)" << client::ExitCodesHelp() << R"(
Examples:
  reacq-stream --camera-id front --fps 2 /dev/video0
  reacq-stream --json --annotate out.mp4 recording.mp4
  reacq-stream --step 10 --annotate annotated/ 'seq/frames/*.jpg'
)";
}

struct Flags {
  std::string source;
  client::ChannelOptions channel;  // --server, TLS, token
  std::string camera_id = "default";
  double fps = 0;
  bool loop = false;
  int start = 1;
  int step = 1;
  long max_frames = -1;
  int in_flight = 0;  // 0 = by source kind
  std::string pose_csv;
  double pose_max_gap_s = 0.5;
  std::string calibration;
  int jpeg_quality = 90;
  bool json = false;
  bool quiet = false;
  std::string annotate;
  double timeout_s = 10;
};

// The flags (core/common/flags.h); std::nullopt to go on, else the exit code.
std::optional<int> ParseFlags(int argc, char** argv, Flags* f) {
  std::ostringstream usage;
  PrintUsage(usage);
  flags::Parser parser("reacq-stream", usage.str());
  CLI::App& app = parser.app();
  client::AddChannelFlags(&app, &f->channel);
  app.add_option("--camera-id", f->camera_id)->check(flags::NonEmpty());
  app.add_option("--fps", f->fps)->check(flags::NumberAtLeast(0));
  app.add_flag("--loop", f->loop);
  app.add_option("--start", f->start)->check(flags::IntAtLeast(1));
  app.add_option("--step", f->step)->check(flags::IntAtLeast(1));
  app.add_option("--max-frames", f->max_frames)->check(flags::IntAtLeast(1));
  app.add_option("--in-flight", f->in_flight)->check(flags::IntAtLeast(1));
  app.add_option("--pose-csv", f->pose_csv);
  app.add_option("--pose-max-gap", f->pose_max_gap_s)->check(flags::NumberAtLeast(0));
  app.add_option("--calibration", f->calibration);
  app.add_option("--jpeg-quality", f->jpeg_quality)->check(flags::IntInRange(1, 100));
  app.add_flag("--json", f->json);
  app.add_flag("--quiet", f->quiet);
  app.add_option("--annotate", f->annotate);
  app.add_option("--timeout", f->timeout_s)->check(flags::NumberAbove(0));
  app.add_option("SOURCE", f->source);
  parser.AddCheck([f] { return f->source.empty() ? "no SOURCE given" : ""; });
  return parser.Parse(argc, argv, std::cout, std::cerr);
}

// Writes annotated frames to a video (opened on the first frame, at its size) or a folder.
class Annotator {
 public:
  Annotator(std::string out, double fps) : out_(std::move(out)), fps_(fps > 0 ? fps : 10.0) {
    std::string ext = fs::path(out_).extension().string();
    for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    video_ = ext == ".mp4" || ext == ".avi" || ext == ".mkv" || ext == ".mov";
    fourcc_ = ext == ".avi" ? cv::VideoWriter::fourcc('M', 'J', 'P', 'G')
                            : cv::VideoWriter::fourcc('m', 'p', '4', 'v');
  }

  std::string Prepare() {
    std::error_code ec;
    if (video_) {
      const fs::path parent = fs::path(out_).parent_path();
      if (!parent.empty() && !fs::is_directory(parent)) {
        return "--annotate: no directory " + parent.string();
      }
    } else {
      fs::create_directories(out_, ec);
      if (ec || !fs::is_directory(out_)) return "--annotate: cannot create directory " + out_;
    }
    return "";
  }

  // Returns "" or an error.
  // `source_name`: the image file the frame came from, or "" (then the frame number names it).
  std::string Write(const cv::Mat& bgr, int frame_number, const std::string& source_name) {
    if (!video_) {
      std::ostringstream name;
      if (source_name.empty()) {
        name << std::setw(6) << std::setfill('0') << frame_number << ".jpg";
      } else {
        name << fs::path(source_name).stem().string() << ".jpg";
      }
      const std::string path = (fs::path(out_) / name.str()).string();
      bool ok = false;
      try {
        ok = cv::imwrite(path, bgr);
      } catch (const cv::Exception&) {
      }
      return ok ? "" : "cannot write " + path;
    }
    if (!writer_.isOpened()) {
      size_ = bgr.size();
      try {
        writer_.open(out_, fourcc_, fps_, size_, true);
      } catch (const cv::Exception& e) {
        return "cannot open video " + out_ + ": " + e.what();
      }
      if (!writer_.isOpened()) return "cannot open video " + out_ + " for writing";
    }
    if (bgr.size() == size_) {
      writer_.write(bgr);
    } else {
      cv::Mat resized;
      cv::resize(bgr, resized, size_);
      writer_.write(resized);
    }
    ++written_;
    return "";
  }

  int written() const { return written_; }

 private:
  std::string out_;
  double fps_;
  bool video_ = false;
  int fourcc_ = 0;
  cv::VideoWriter writer_;
  cv::Size size_;
  int written_ = 0;
};

struct Pending {
  cv::Mat image;
  int number = 0;
  std::string name;
};

struct Stats {
  long sent = 0, processed = 0, dropped = 0, with_detections = 0;
  std::map<std::string, long> detections_by_name;
  long views_added = 0;
};

class Streamer {
 public:
  explicit Streamer(const Flags& flags) : flags_(flags) {}

  int Run() {
    auto source_or = OpenSource(flags_.source, flags_.fps);
    if (!source_or.ok()) return Error(source_or.status().message());
    source_ = std::move(*source_or);
    if (!flags_.pose_csv.empty()) {
      auto table = PoseTable::Load(flags_.pose_csv);
      if (!table.ok()) return Error(table.status().message());
      poses_ = std::move(*table);
    }
    max_in_flight_ = flags_.in_flight > 0 ? flags_.in_flight : source_->live() ? 2 : 1;
    if (!flags_.annotate.empty()) {
      annotator_.emplace(flags_.annotate, flags_.fps > 0 ? flags_.fps : source_->fps());
      const std::string err = annotator_->Prepare();
      if (!err.empty()) return Error(err);
    }

    auto channel_or = client::MakeChannel(flags_.channel);
    if (!channel_or.ok()) return Error(channel_or.status().message());
    std::shared_ptr<grpc::Channel> channel = *channel_or;
    if (!channel->WaitForConnected(
            std::chrono::system_clock::now() +
            std::chrono::milliseconds(static_cast<int64_t>(flags_.timeout_s * 1000)))) {
      return Error("cannot connect to reacq-server at " + flags_.channel.address + " within " +
                   std::to_string(static_cast<int>(flags_.timeout_s)) + " s (" +
                   client::DescribeChannel(flags_.channel) +
                   (flags_.channel.tls() ? "" : "; if the server uses TLS, give --tls-ca FILE") +
                   ")");
    }
    stub_ = pb::Reacquisition::NewStub(channel);

    if (!flags_.calibration.empty()) {
      auto calibration = LoadCalibrationFile(flags_.calibration);
      if (!calibration.ok()) return Error(calibration.status().message());
      pb::RegisterCameraRequest request;
      request.set_camera_id(flags_.camera_id);
      auto* c = request.mutable_calibration();
      c->set_fx(calibration->fx);
      c->set_fy(calibration->fy);
      c->set_cx(calibration->cx);
      c->set_cy(calibration->cy);
      for (double k : calibration->distortion) c->add_distortion(k);
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
      pb::RegisterCameraResponse response;
      const grpc::Status s = stub_->RegisterCamera(&ctx, request, &response);
      if (!s.ok()) return Error("RegisterCamera: " + client::DescribeError(s, flags_.channel));
    }

    if (!flags_.quiet) {
      std::cerr << "reacq-stream: " << source_->Describe() << " -> " << flags_.channel.address
                << " (" << client::DescribeChannel(flags_.channel) << ")"
                << " as camera \"" << flags_.camera_id << "\"\n";
    }
    std::signal(SIGINT, OnSignal);
    std::signal(SIGTERM, OnSignal);

    grpc::ClientContext ctx;
    stream_ = stub_->Detect(&ctx);
    std::thread reader([this] { ReadResponses(); });
    const std::string send_error = SendFrames();
    stream_->WritesDone();
    reader.join();
    const grpc::Status status = stream_->Finish();
    PrintSummary();
    if (!status.ok()) {
      return Error("the server ended the stream: " +
                   client::DescribeError(status, flags_.channel));
    }
    if (!send_error.empty()) return Error(send_error);
    if (stats_.sent == 0 && !g_stop) {
      return Error("no frame could be read from " + source_->Describe() +
                   (flags_.start > 1 ? " (is --start past its end?)" : ""));
    }
    if (!annotate_error_.empty()) return Error(annotate_error_);
    return client::kExitOk;
  }

 private:
  int Error(const std::string& message) {
    std::cerr << "reacq-stream: " << message << "\n";
    return client::kExitFailed;
  }

  std::string SendFrames() {
    using Clock = std::chrono::steady_clock;
    const auto period = flags_.fps > 0 ? std::chrono::duration<double>(1.0 / flags_.fps)
                                       : std::chrono::duration<double>(0);
    auto next_send = Clock::now();
    uint64_t sequence = 0;
    SourceFrame frame;
    while (!g_stop) {
      if (flags_.max_frames >= 0 && stats_.sent >= flags_.max_frames) break;
      if (!source_->Read(&frame)) {
        if (flags_.loop && source_->Rewind() && source_->Read(&frame)) {
          // continue with the first frame
        } else {
          break;
        }
      }
      if (frame.number < flags_.start || (frame.number - flags_.start) % flags_.step != 0) continue;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [&] { return in_flight_ < max_in_flight_ || reader_done_ || g_stop; });
        if (reader_done_) return "";
        if (g_stop) break;
      }
      if (period.count() > 0) {
        std::this_thread::sleep_until(next_send);
        next_send = std::max(next_send + std::chrono::duration_cast<Clock::duration>(period),
                             Clock::now() - std::chrono::duration_cast<Clock::duration>(period));
      }
      std::vector<uchar> jpeg;
      try {
        if (!cv::imencode(".jpg", frame.image, jpeg,
                          {cv::IMWRITE_JPEG_QUALITY, flags_.jpeg_quality})) {
          return "cannot JPEG-encode frame " + std::to_string(frame.number);
        }
      } catch (const cv::Exception& e) {
        return "cannot JPEG-encode frame " + std::to_string(frame.number) + ": " + e.what();
      }
      const int64_t now_ns = WallClockNs();
      pb::DetectRequest request;
      pb::Frame* f = request.mutable_frame();
      f->set_camera_id(flags_.camera_id);
      f->set_timestamp_ns(now_ns);
      f->set_sequence(++sequence);
      f->mutable_image()->set_encoded(jpeg.data(), jpeg.size());
      if (poses_) {
        const auto pose = poses_->Lookup(frame, now_ns * 1e-9, flags_.pose_max_gap_s);
        if (pose) {
          pb::Pose* p = f->mutable_robot_pose();
          p->set_x_m(pose->x_m);
          p->set_y_m(pose->y_m);
          p->set_z_m(pose->z_m);
          p->set_roll_rad(pose->roll_rad);
          p->set_pitch_rad(pose->pitch_rad);
          p->set_yaw_rad(pose->yaw_rad);
        }
      }
      {
        std::lock_guard<std::mutex> lock(mutex_);
        pending_[sequence] =
            Pending{annotator_ ? frame.image.clone() : cv::Mat(), frame.number, frame.name};
        ++in_flight_;
      }
      if (!stream_->Write(request)) return "";  // the stream broke: Finish() says why
      ++stats_.sent;
    }
    return "";
  }

  void ReadResponses() {
    pb::DetectResponse response;
    while (stream_->Read(&response)) {
      Pending pending;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        in_flight_ -= 1 + static_cast<long>(response.frames_dropped());
        if (in_flight_ < 0) in_flight_ = 0;
        auto it = pending_.find(response.sequence());
        if (it != pending_.end()) pending = std::move(it->second);
        pending_.erase(pending_.begin(), pending_.upper_bound(response.sequence()));
      }
      cv_.notify_all();
      Report(response, pending);
    }
    std::lock_guard<std::mutex> lock(mutex_);
    reader_done_ = true;
    cv_.notify_all();
  }

  void Report(const pb::DetectResponse& r, const Pending& pending) {
    ++stats_.processed;
    stats_.dropped += static_cast<long>(r.frames_dropped());
    if (r.detections_size() > 0) ++stats_.with_detections;
    for (const auto& d : r.detections()) ++stats_.detections_by_name[d.name()];
    stats_.views_added += r.views_added_size();
    if (flags_.json) {
      // The shared DetectResponse form, plus which frame of the source it was.
      json out = client::DetectResponseJson(r);
      out["source_frame"] = pending.number;
      out["source_name"] = pending.name;
      std::cout << out.dump() << std::endl;
    } else if (!flags_.quiet) {
      std::ostringstream line;
      line << "[" << r.camera_id() << "] frame " << pending.number
           << (pending.name.empty() ? "" : " " + pending.name) << " (server #" << r.frame_id()
           << ", " << std::fixed << std::setprecision(0) << r.processing_ms() << " ms):";
      if (r.detections_size() == 0) line << " no object";
      for (int i = 0; i < r.detections_size(); ++i) {
        const auto& d = r.detections(i);
        double cx = 0, cy = 0;
        for (const auto& p : d.polygon().points()) {
          cx += p.x();
          cy += p.y();
        }
        const int n = std::max(1, d.polygon().points_size());
        line << (i ? ";" : "") << " " << d.name() << " " << std::setprecision(2) << d.confidence()
             << " at (" << std::setprecision(0) << cx / n << ", " << cy / n << ") px, "
             << d.num_inliers() << " inliers";
      }
      if (r.frames_dropped() > 0) line << "  [server dropped " << r.frames_dropped() << " frames]";
      std::cout << line.str() << "\n";
      for (const auto& v : r.views_added()) {
        std::cout << "  + view " << v.view_id() << " added to " << v.name() << " (scale "
                  << std::setprecision(2) << v.scale_to_teach() << (v.reason().empty() ? "" : ", ")
                  << v.reason() << ")\n";
      }
      std::cout << std::flush;
    }
    if (annotator_ && !pending.image.empty() && annotate_error_.empty()) {
      cv::Mat bgr = ToBgr(pending.image);
      for (const auto& d : r.detections()) {
        Polygon polygon;
        for (const auto& p : d.polygon().points()) polygon.emplace_back(p.x(), p.y());
        std::ostringstream label;
        label << d.name() << " " << std::fixed << std::setprecision(2) << d.confidence();
        DrawLabelledPolygon(&bgr, polygon, label.str(), ColorForId(d.object_id()));
      }
      std::ostringstream banner;
      banner << flags_.camera_id << "  frame " << pending.number << " " << pending.name;
      const double scale = std::max(0.4, std::max(bgr.cols, bgr.rows) / 1600.0);
      cv::putText(bgr, banner.str(), cv::Point(8, bgr.rows - 10), cv::FONT_HERSHEY_SIMPLEX, scale,
                  cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
      cv::putText(bgr, banner.str(), cv::Point(8, bgr.rows - 10), cv::FONT_HERSHEY_SIMPLEX, scale,
                  cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
      annotate_error_ = annotator_->Write(bgr, pending.number, pending.name);
    }
  }

  void PrintSummary() const {
    std::ostream& out = std::cerr;
    out << "reacq-stream: sent " << stats_.sent << " frames, " << stats_.processed << " processed, "
        << stats_.dropped << " dropped by the server, " << stats_.with_detections
        << " with detections";
    for (const auto& [name, n] : stats_.detections_by_name) out << "; " << name << " " << n;
    if (stats_.views_added > 0) out << "; " << stats_.views_added << " views added";
    if (annotator_) out << "; annotated frames in " << flags_.annotate;
    out << "\n";
  }

  const Flags& flags_;
  std::unique_ptr<FrameSource> source_;
  std::optional<PoseTable> poses_;
  std::optional<Annotator> annotator_;
  std::string annotate_error_;
  std::unique_ptr<pb::Reacquisition::Stub> stub_;
  std::unique_ptr<grpc::ClientReaderWriter<pb::DetectRequest, pb::DetectResponse>> stream_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::map<uint64_t, Pending> pending_;
  long in_flight_ = 0;
  long max_in_flight_ = 1;
  bool reader_done_ = false;
  Stats stats_;
};

}  // namespace
}  // namespace reacq::stream

int main(int argc, char** argv) {
  reacq::stream::Flags flags;
  if (const std::optional<int> exit = reacq::stream::ParseFlags(argc, argv, &flags)) return *exit;
  return reacq::stream::Streamer(flags).Run();
}
