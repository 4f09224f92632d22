// Writes the seed corpora of the fuzz harnesses: reacq-make-fuzz-seeds SOURCE_DIR OUT_DIR
// (OUT_DIR/<harness>/seed-*). Run once; the output is checked in as tests/fuzz/corpus/.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "core/model/model.h"
#include "reacq/v1/reacq.pb.h"

namespace {

std::string Read(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void Write(const std::string& dir, const std::string& name, const std::string& bytes) {
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/" + name, std::ios::binary) << bytes;
}

std::string Encode(const char* ext, const cv::Mat& image, const std::vector<int>& params = {}) {
  std::vector<uchar> buffer;
  cv::imencode(ext, image, buffer, params);
  return std::string(buffer.begin(), buffer.end());
}

void SetSquare(reacq::v1::Polygon* p, double a, double b) {
  for (auto [x, y] : std::vector<std::pair<double, double>>{{a, a}, {b, a}, {b, b}, {a, b}}) {
    reacq::v1::Point2* q = p->add_points();
    q->set_x(x);
    q->set_y(y);
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: reacq-make-fuzz-seeds SOURCE_DIR OUT_DIR\n";
    return 2;
  }
  const std::string src = argv[1], out = argv[2];
  cv::Mat small(24, 32, CV_8UC3);
  cv::randu(small, 0, 256);
  cv::Mat grey(24, 32, CV_8UC1, cv::Scalar(90));

  // image
  const std::string jpeg = Encode(".jpg", small, {cv::IMWRITE_JPEG_QUALITY, 80});
  Write(out + "/image", "seed-small.jpg", jpeg);
  Write(out + "/image", "seed-progressive.jpg",
        Encode(".jpg", small, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  Write(out + "/image", "seed-grey.jpg", Encode(".jpg", grey));
  Write(out + "/image", "seed-small.png", Encode(".png", small));
  Write(out + "/image", "seed-grey16.png", Encode(".png", cv::Mat(8, 8, CV_16UC1, cv::Scalar(999))));
  Write(out + "/image", "seed-rgba.png", Encode(".png", cv::Mat(8, 8, CV_8UC4, cv::Scalar(1, 2, 3, 4))));
  Write(out + "/image", "seed-truncated.jpg", jpeg.substr(0, jpeg.size() / 2));

  // request: first byte 0 = TeachRequest, 1 = DetectRequest, 2 = Frame
  {
    reacq::v1::TeachRequest teach;
    teach.set_name("tire pallet");
    teach.mutable_frame()->mutable_image()->set_encoded(jpeg);
    teach.mutable_frame()->set_camera_id("front");
    SetSquare(teach.mutable_gesture(), 2, 20);
    Write(out + "/request", "seed-teach", std::string(1, '\0') + teach.SerializeAsString());
    reacq::v1::TeachRequest by_ref;
    by_ref.set_name("box");
    by_ref.mutable_frame_ref()->set_camera_id("front");
    by_ref.mutable_frame_ref()->set_sequence(7);
    SetSquare(by_ref.mutable_gesture(), 1, 5);
    Write(out + "/request", "seed-teach-ref", std::string(1, '\0') + by_ref.SerializeAsString());
    reacq::v1::DetectRequest detect;
    reacq::v1::RawImage* raw = detect.mutable_frame()->mutable_image()->mutable_raw();
    raw->set_width(8);
    raw->set_height(4);
    raw->set_format(reacq::v1::PIXEL_FORMAT_GRAY8);
    raw->set_data(std::string(32, '\x40'));
    detect.mutable_frame()->set_sequence(3);
    Write(out + "/request", "seed-detect-raw", std::string(1, '\1') + detect.SerializeAsString());
    reacq::v1::Frame frame;
    frame.mutable_image()->set_encoded(Encode(".png", grey));
    frame.set_timestamp_ns(1700000000000000000LL);
    frame.mutable_robot_pose()->set_x_m(1.5);
    frame.mutable_robot_pose()->set_yaw_rad(0.3);
    reacq::v1::CameraCalibration* c = frame.mutable_calibration();
    c->set_fx(500);
    c->set_fy(500);
    c->set_cx(16);
    c->set_cy(12);
    c->add_distortion(-0.1);
    Write(out + "/request", "seed-frame", std::string(1, '\2') + frame.SerializeAsString());
  }

  // polygon: width/8, height/8, mode (odd = serialized v1::Polygon), then the points
  {
    std::string raw("\x40\x40\x00", 3);
    for (double v : {10.0, 10.0, 200.0, 10.0, 200.0, 150.0, 10.0, 150.0}) {
      raw.append(reinterpret_cast<const char*>(&v), sizeof v);
    }
    Write(out + "/polygon", "seed-raw-square", raw);
    reacq::v1::Polygon wire;
    SetSquare(&wire, 4, 100);
    Write(out + "/polygon", "seed-wire-square", std::string("\x40\x40\x01", 3) + wire.SerializeAsString());
  }

  // model
  {
    reacq::Object o;
    o.id = 3;
    o.name = "box";
    o.created_ns = 1600000000000000000LL;
    for (int k = 1; k <= 2; ++k) {
      reacq::View v;
      v.id = k;
      v.camera_id = "front";
      v.from_user = k == 1;
      v.gesture = {{1, 1}, {30, 1}, {30, 20}, {1, 20}};
      v.teach_gesture_undistorted = v.gesture;
      v.image_width = 32;
      v.image_height = 24;
      v.points = {{5, 5}, {10, 12}, {20, 8}};
      v.points_undistorted = v.points;
      v.descriptors = cv::Mat(3, 128, CV_8U, cv::Scalar(k * 7));
      if (k == 2) v.robot_pose = reacq::Pose6D{1, 2, 0, 0, 0, 0.5};
      o.views.push_back(v);
    }
    o.next_view_id = 3;
    o.last_seen = reacq::LastSeen{1700000000000000000LL, "front", {{1, 1}, {9, 1}, {9, 9}}, 0.7, 2,
                                  std::nullopt};
    o.world = reacq::WorldEstimate{1, 2, 0, 0.25};
    Write(out + "/model", "seed-object", reacq::SerializeObject(o));
    Write(out + "/model", "seed-view", reacq::SerializeView(o.views[1]));
  }

  // config
  Write(out + "/config", "seed-deploy.conf", Read(src + "/deploy/reacq-server.conf"));
  Write(out + "/config", "seed-short.conf",
        "[server]\nlisten = 127.0.0.1:0\n[limits]\nqueue_depth = 3\nmax_image_width = 640\n"
        "[engine]\npreset = paper\ns_min = 0.85\nmax_views = 4\n");
  std::cout << "seeds written to " << out << "\n";
  return 0;
}
