#include "tests/testlib/synthetic_scene.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <sstream>
#include <string>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

// The ground truth here is computed with OpenCV and plain arithmetic only, never with the core
// functions under test (Apply, Distort/UndistortPoint, ...), so a bug there cannot hide itself.

namespace reacq::testing {
namespace {

constexpr double kPi = 3.14159265358979323846;

cv::Point2d Project(const Homography& h, const cv::Point2d& p) {
  const double x = h(0, 0) * p.x + h(0, 1) * p.y + h(0, 2);
  const double y = h(1, 0) * p.x + h(1, 1) * p.y + h(1, 2);
  const double w = h(2, 0) * p.x + h(2, 1) * p.y + h(2, 2);
  return {x / w, y / w};
}

Polygon ProjectPolygon(const Homography& h, const Polygon& polygon) {
  Polygon out;
  out.reserve(polygon.size());
  for (const auto& p : polygon) out.push_back(Project(h, p));
  return out;
}

// Local linear scale of h at p: sqrt(|det J|).
double LocalScale(const Homography& h, const cv::Point2d& p) {
  const double w = h(2, 0) * p.x + h(2, 1) * p.y + h(2, 2);
  const cv::Point2d q = Project(h, p);
  const double j00 = (h(0, 0) - q.x * h(2, 0)) / w;
  const double j01 = (h(0, 1) - q.x * h(2, 1)) / w;
  const double j10 = (h(1, 0) - q.y * h(2, 0)) / w;
  const double j11 = (h(1, 1) - q.y * h(2, 1)) / w;
  return std::sqrt(std::abs(j00 * j11 - j01 * j10));
}

cv::Scalar RandomColour(cv::RNG& rng) {
  return cv::Scalar(rng.uniform(0, 256), rng.uniform(0, 256), rng.uniform(0, 256));
}

std::string RandomGlyphs(cv::RNG& rng, int n) {
  static const char kGlyphs[] = "ABCDEFGHJKLMNPQRSTUVWXYZ0123456789#&@%?$";
  std::string s;
  for (int i = 0; i < n; ++i) s += kGlyphs[rng.uniform(0, static_cast<int>(sizeof(kGlyphs)) - 1)];
  return s;
}

// One random element of characteristic size `size` px.
void DrawElement(cv::RNG& rng, double size, cv::Mat* img) {
  const cv::Point2f c(rng.uniform(0.f, static_cast<float>(img->cols)),
                      rng.uniform(0.f, static_cast<float>(img->rows)));
  const cv::Scalar colour = RandomColour(rng);
  const int thickness = std::max(1, static_cast<int>(std::lround(size / 9.0)));
  switch (rng.uniform(0, 6)) {
    case 0: {  // filled ellipse
      const cv::Size axes(std::max(1, static_cast<int>(size * rng.uniform(0.2, 0.55))),
                          std::max(1, static_cast<int>(size * rng.uniform(0.2, 0.55))));
      cv::ellipse(*img, c, axes, rng.uniform(0.0, 180.0), 0, 360, colour, cv::FILLED, cv::LINE_AA);
      break;
    }
    case 1: {  // rotated filled rectangle
      const cv::RotatedRect r(c, cv::Size2f(static_cast<float>(size * rng.uniform(0.3, 1.0)),
                                           static_cast<float>(size * rng.uniform(0.2, 0.7))),
                              rng.uniform(0.f, 180.f));
      cv::Point2f v[4];
      r.points(v);
      std::vector<cv::Point> pts;
      for (const auto& p : v) pts.emplace_back(cvRound(p.x), cvRound(p.y));
      cv::fillConvexPoly(*img, pts, colour, cv::LINE_AA);
      break;
    }
    case 2: {  // line segment
      const double a = rng.uniform(0.0, 2 * kPi);
      const double len = size * rng.uniform(0.5, 1.2);
      const cv::Point2f d(static_cast<float>(std::cos(a) * len / 2),
                          static_cast<float>(std::sin(a) * len / 2));
      cv::line(*img, c - d, c + d, colour, thickness, cv::LINE_AA);
      break;
    }
    case 3: {  // text-like glyph string
      const int font = rng.uniform(0, 2) ? cv::FONT_HERSHEY_SIMPLEX : cv::FONT_HERSHEY_DUPLEX;
      const int height = std::max(4, static_cast<int>(size * 0.5));
      const double font_scale = cv::getFontScaleFromHeight(font, height, thickness);
      cv::putText(*img, RandomGlyphs(rng, rng.uniform(2, 6)), cv::Point(cvRound(c.x), cvRound(c.y)),
                  font, font_scale, colour, thickness, cv::LINE_AA);
      break;
    }
    case 4: {  // ring
      const int radius = std::max(2, static_cast<int>(size * rng.uniform(0.2, 0.5)));
      cv::circle(*img, c, radius, colour, thickness, cv::LINE_AA);
      break;
    }
    default: {  // triangle
      std::vector<cv::Point> pts;
      for (int k = 0; k < 3; ++k) {
        const double a = rng.uniform(0.0, 2 * kPi);
        const double r = size * rng.uniform(0.25, 0.6);
        pts.emplace_back(cvRound(c.x + r * std::cos(a)), cvRound(c.y + r * std::sin(a)));
      }
      cv::fillConvexPoly(*img, pts, colour, cv::LINE_AA);
      break;
    }
  }
}

}  // namespace

cv::Mat MakeTexture(int width, int height, uint64_t seed) {
  cv::RNG rng(seed * 0x9E3779B97F4A7C15ULL + 0x2545F4914F6CDD1DULL);
  // Shaded background: low- plus mid-frequency colour noise.
  cv::Mat low(std::max(2, height / 64), std::max(2, width / 64), CV_32FC3);
  rng.fill(low, cv::RNG::UNIFORM, cv::Scalar::all(30), cv::Scalar::all(225));
  cv::resize(low, low, cv::Size(width, height), 0, 0, cv::INTER_CUBIC);
  cv::Mat mid(std::max(2, height / 16), std::max(2, width / 16), CV_32FC3);
  rng.fill(mid, cv::RNG::UNIFORM, cv::Scalar::all(-35), cv::Scalar::all(35));
  cv::resize(mid, mid, cv::Size(width, height), 0, 0, cv::INTER_CUBIC);
  cv::Mat img;
  cv::Mat(low + mid).convertTo(img, CV_8UC3);

  // Elements from coarse to fine, so that finer ones sit on top of coarser ones; each level
  // covers the texture about `density` times over.
  const double base = std::min(width, height);
  const struct {
    double size_frac;
    double density;
  } kLevels[] = {{0.20, 0.6}, {0.10, 0.4}, {0.05, 0.25}, {0.025, 0.12}, {0.0125, 0.06}};
  for (const auto& level : kLevels) {
    const double size = std::max(3.0, base * level.size_frac);
    const int count = static_cast<int>(level.density * width * height / (size * size));
    for (int i = 0; i < count; ++i) DrawElement(rng, size, &img);
  }
  return img;
}

cv::Mat MakeFlatImage(int width, int height, int grey) {
  return cv::Mat(height, width, CV_8UC3, cv::Scalar::all(grey));
}

cv::Mat MakeClutter(int width, int height, uint64_t seed) {
  return MakeTexture(width, height, seed ^ 0xC1177E5ULL);
}

Homography SimilarityAbout(double scale, double rotation_deg, const cv::Point2d& texture_center,
                           const cv::Point2d& frame_center) {
  // y points down, so a positive angle turns counter-clockwise on screen: x' = c x + s y.
  const double a = rotation_deg * kPi / 180.0;
  const double c = scale * std::cos(a);
  const double s = scale * std::sin(a);
  const Homography rs(c, s, 0, -s, c, 0, 0, 0, 1);
  return Translation(frame_center.x, frame_center.y) * rs *
         Translation(-texture_center.x, -texture_center.y);
}

Homography TiltAbout(double yaw_deg, double pitch_deg, double focal_px,
                     const cv::Point2d& center) {
  // The plane turns by R about its own centre (kept at depth d, seen fronto-parallel at
  // `center`): with u = f X / d the fronto-parallel image coordinates, the tilted view is
  // u' = (r11 u + r12 v) / (r31 u / f + r32 v / f + 1) (and likewise v'), independent of d.
  const double y = yaw_deg * kPi / 180.0;
  const double p = pitch_deg * kPi / 180.0;
  const cv::Matx33d ry(std::cos(y), 0, std::sin(y), 0, 1, 0, -std::sin(y), 0, std::cos(y));
  const cv::Matx33d rx(1, 0, 0, 0, std::cos(p), -std::sin(p), 0, std::sin(p), std::cos(p));
  const cv::Matx33d r = rx * ry;
  const Homography tilt(r(0, 0), r(0, 1), 0, r(1, 0), r(1, 1), 0, r(2, 0) / focal_px,
                        r(2, 1) / focal_px, 1);
  return Translation(center.x, center.y) * tilt * Translation(-center.x, -center.y);
}

Homography Translation(double dx, double dy) { return Homography(1, 0, dx, 0, 1, dy, 0, 0, 1); }

void RenderPlane(const cv::Mat& texture, const Homography& frame_from_texture, cv::Mat* frame) {
  CV_Assert(texture.type() == CV_8UC3 && frame->type() == CV_8UC3);
  const cv::Point2d centre(texture.cols / 2.0, texture.rows / 2.0);
  const double scale = LocalScale(frame_from_texture, centre);
  cv::Mat source;  // never a shallow copy of `texture`: the blur would write into it
  if (scale >= 0.99) {
    source = texture;
  } else {
    // Low-pass for the minification (Gaussian anti-aliasing, sigma ~ 0.5 * sqrt(f^2 - 1)).
    const double f = 1.0 / scale;
    const double sigma = 0.5 * std::sqrt(f * f - 1.0);
    cv::GaussianBlur(texture, source, cv::Size(), sigma, sigma, cv::BORDER_REPLICATE);
  }
  const cv::Mat h(frame_from_texture);
  cv::Mat warped;
  cv::warpPerspective(source, warped, h, frame->size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::Mat coverage;
  cv::warpPerspective(cv::Mat(texture.size(), CV_32F, cv::Scalar(1.0)), coverage, h, frame->size(),
                      cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0.0));
  cv::Mat coverage3;
  cv::merge(std::vector<cv::Mat>{coverage, coverage, coverage}, coverage3);
  cv::Mat f32, w32;
  frame->convertTo(f32, CV_32FC3);
  warped.convertTo(w32, CV_32FC3);
  cv::Mat blended = f32.mul(cv::Scalar::all(1.0) - coverage3) + w32.mul(coverage3);
  blended.convertTo(*frame, CV_8UC3);
}

void ApplyPhotometric(const PhotometricOptions& options, uint64_t seed, cv::Mat* frame) {
  if (options.blur_sigma > 0.0) {
    cv::GaussianBlur(*frame, *frame, cv::Size(), options.blur_sigma, options.blur_sigma,
                     cv::BORDER_REPLICATE);
  }
  if (options.contrast == 1.0 && options.brightness == 0.0 && options.noise_sigma <= 0.0) return;
  cv::Mat f32;
  frame->convertTo(f32, CV_32F, options.contrast, options.brightness);
  if (options.noise_sigma > 0.0) {
    cv::RNG rng(seed * 0xD1B54A32D192ED03ULL + 0x8CB92BA72F3D8DD7ULL);
    cv::Mat noise(f32.size(), f32.type());
    rng.fill(noise, cv::RNG::NORMAL, cv::Scalar::all(0.0), cv::Scalar::all(options.noise_sigma));
    f32 += noise;
  }
  f32.convertTo(*frame, CV_8U);
}

const cv::Mat& ObjectTexture(uint64_t seed) {
  static std::mutex mutex;
  static std::map<uint64_t, cv::Mat> made;  // references stay valid as it grows
  std::lock_guard<std::mutex> lock(mutex);
  cv::Mat& t = made[seed];
  if (t.empty()) t = MakeTexture(kObjectTextureWidth, kObjectTextureHeight, seed);
  return t;
}

const Polygon& ObjectGesture() {
  static const Polygon g = DefaultGesture(kObjectTextureWidth, kObjectTextureHeight);
  return g;
}

Polygon DefaultGesture(int texture_width, int texture_height) {
  const double w = texture_width;
  const double h = texture_height;
  // Clockwise on screen (y down), like a lasso drawn around the object.
  return {{0.25 * w, 0.06 * h}, {0.80 * w, 0.08 * h}, {0.95 * w, 0.50 * h},
          {0.78 * w, 0.93 * h}, {0.20 * w, 0.95 * h}, {0.05 * w, 0.52 * h}};
}

TeachFrame MakeTeachFrame(const cv::Mat& texture, const Polygon& gesture_texture,
                          const TeachFrameOptions& options) {
  TeachFrame out;
  const cv::Point2d centre =
      options.center.value_or(cv::Point2d(options.frame_width / 2.0, options.frame_height / 2.0));
  out.teach_from_texture =
      SimilarityAbout(options.scale, 0.0, {texture.cols / 2.0, texture.rows / 2.0}, centre);
  out.image = MakeClutter(options.frame_width, options.frame_height, options.clutter_seed);
  RenderPlane(texture, out.teach_from_texture, &out.image);
  ApplyPhotometric(options.photometric, options.noise_seed, &out.image);
  out.gesture_texture = gesture_texture;
  out.gesture_teach = ProjectPolygon(out.teach_from_texture, gesture_texture);
  return out;
}

namespace {

cv::Mat CameraMatrix(const CameraCalibration& c) {
  return (cv::Mat_<double>(3, 3) << c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
}
cv::Mat DistortionVector(const CameraCalibration& c) {
  return (cv::Mat_<double>(1, 5) << c.distortion[0], c.distortion[1], c.distortion[2],
          c.distortion[3], c.distortion[4]);
}

// Observed (distorted) px of ideal (undistorted) px, by OpenCV's projectPoints.
Polygon DistortWithOpenCv(const CameraCalibration& camera, const Polygon& undistorted) {
  std::vector<cv::Point3d> rays;
  for (const auto& p : undistorted) {
    rays.emplace_back((p.x - camera.cx) / camera.fx, (p.y - camera.cy) / camera.fy, 1.0);
  }
  std::vector<cv::Point2d> out;
  cv::projectPoints(rays, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), CameraMatrix(camera),
                    DistortionVector(camera), out);
  return out;
}

// The ideal frame seen through the lens: output pixel p shows ideal(undistort(p)).
cv::Mat DistortImage(const CameraCalibration& camera, const cv::Mat& ideal) {
  std::vector<cv::Point2f> pixels;
  pixels.reserve(static_cast<size_t>(ideal.rows) * ideal.cols);
  for (int y = 0; y < ideal.rows; ++y) {
    for (int x = 0; x < ideal.cols; ++x) pixels.emplace_back(static_cast<float>(x), static_cast<float>(y));
  }
  std::vector<cv::Point2f> undistorted;
  const cv::Mat k = CameraMatrix(camera);
  cv::undistortPoints(pixels, undistorted, k, DistortionVector(camera), cv::noArray(), k,
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-9));
  cv::Mat map(ideal.size(), CV_32FC2);
  for (int y = 0; y < ideal.rows; ++y) {
    for (int x = 0; x < ideal.cols; ++x) {
      const cv::Point2f& u = undistorted[static_cast<size_t>(y) * ideal.cols + x];
      map.at<cv::Vec2f>(y, x) = cv::Vec2f(u.x, u.y);
    }
  }
  cv::Mat out;
  cv::remap(ideal, out, map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  return out;
}

}  // namespace

Scene MakeScene(const cv::Mat& texture, const Polygon& gesture_texture,
                const SceneOptions& options) {
  Scene out;
  out.image = MakeClutter(options.frame_width, options.frame_height, options.clutter_seed);
  for (const Distractor& d : options.distractors) {
    RenderPlane(d.texture, d.frame_from_texture, &out.image);
    out.distractor_polygons.push_back(ProjectPolygon(d.frame_from_texture, gesture_texture));
  }
  RenderPlane(texture, options.frame_from_texture, &out.image);
  out.frame_from_texture = options.frame_from_texture;
  out.gesture_texture = gesture_texture;
  out.true_polygon = ProjectPolygon(options.frame_from_texture, gesture_texture);
  const bool distorted = options.camera && options.camera->fx > 0.0 &&
                         std::any_of(options.camera->distortion.begin(),
                                     options.camera->distortion.end(),
                                     [](double d) { return d != 0.0; });
  if (distorted) {
    out.image = DistortImage(*options.camera, out.image);
    out.true_polygon = DistortWithOpenCv(*options.camera, out.true_polygon);
    for (auto& p : out.distractor_polygons) p = DistortWithOpenCv(*options.camera, p);
  }
  ApplyPhotometric(options.photometric, options.noise_seed, &out.image);
  return out;
}

std::vector<double> CornerErrors(const Polygon& reported, const Polygon& truth) {
  std::vector<double> out;
  if (reported.size() != truth.size()) return out;
  for (size_t i = 0; i < truth.size(); ++i) out.push_back(cv::norm(reported[i] - truth[i]));
  return out;
}

double MeanCornerError(const Polygon& reported, const Polygon& truth) {
  const std::vector<double> e = CornerErrors(reported, truth);
  if (e.empty()) return std::numeric_limits<double>::infinity();
  double sum = 0;
  for (double v : e) sum += v;
  return sum / static_cast<double>(e.size());
}

double MaxCornerError(const Polygon& reported, const Polygon& truth) {
  const std::vector<double> e = CornerErrors(reported, truth);
  if (e.empty()) return std::numeric_limits<double>::infinity();
  return *std::max_element(e.begin(), e.end());
}

double HomographyCornerError(const Homography& estimated, const Homography& truth,
                             const Polygon& polygon) {
  return MeanCornerError(ProjectPolygon(estimated, polygon), ProjectPolygon(truth, polygon));
}

std::string ToString(const Polygon& polygon) {
  std::ostringstream s;
  s.precision(2);
  s << std::fixed;
  for (size_t i = 0; i < polygon.size(); ++i) {
    s << (i ? " " : "") << "(" << polygon[i].x << ", " << polygon[i].y << ")";
  }
  return s.str();
}

std::vector<ApproachStep> PlanApproach(const cv::Size& texture_size, double teach_scale,
                                       const ApproachOptions& options) {
  std::vector<ApproachStep> steps;
  cv::RNG rng(options.seed * 0xA24BAED4963EE407ULL + 0x9FB21C651E98DF25ULL);
  double rotation = 0.0;
  cv::Point2d drift(0, 0);
  const int n = std::max(1, options.num_frames);
  const double ratio = options.end_scale / options.start_scale;
  for (int k = 0; k < n; ++k) {
    const double t = n == 1 ? 1.0 : static_cast<double>(k) / (n - 1);
    ApproachStep step;
    step.relative_scale = options.start_scale * std::pow(ratio, t);
    // Bounded random walks for the drift.
    rotation = std::clamp(rotation + rng.gaussian(options.max_rotation_drift_deg / 4.0),
                          -options.max_rotation_drift_deg, options.max_rotation_drift_deg);
    drift.x = std::clamp(drift.x + rng.gaussian(options.max_translation_drift_px / 4.0),
                         -options.max_translation_drift_px, options.max_translation_drift_px);
    drift.y = std::clamp(drift.y + rng.gaussian(options.max_translation_drift_px / 4.0),
                         -options.max_translation_drift_px, options.max_translation_drift_px);
    const cv::Point2d centre(options.frame_width / 2.0 + drift.x,
                             options.frame_height / 2.0 + drift.y);
    step.frame_from_texture =
        SimilarityAbout(teach_scale * step.relative_scale, rotation,
                        {texture_size.width / 2.0, texture_size.height / 2.0}, centre);
    if (options.end_yaw_deg != 0.0) {
      step.frame_from_texture =
          TiltAbout(options.end_yaw_deg * t, 0.0, options.focal_px, centre) * step.frame_from_texture;
    }
    step.blur_sigma = options.blur_sigma_far + (options.blur_sigma_near - options.blur_sigma_far) * t;
    if (step.blur_sigma < 0.05) step.blur_sigma = 0.0;
    steps.push_back(step);
  }
  return steps;
}

Scene RenderApproachFrame(const cv::Mat& texture, const Polygon& gesture_texture,
                          const ApproachStep& step, int index, const ApproachOptions& options) {
  SceneOptions scene;
  scene.frame_width = options.frame_width;
  scene.frame_height = options.frame_height;
  scene.frame_from_texture = step.frame_from_texture;
  // The background changes slowly with the approach: one clutter for the whole sequence.
  scene.clutter_seed = options.seed + 5000;
  scene.photometric.noise_sigma = options.noise_sigma;
  scene.photometric.blur_sigma = step.blur_sigma;
  scene.noise_seed = options.seed * 1000 + static_cast<uint64_t>(index);
  return MakeScene(texture, gesture_texture, scene);
}

}  // namespace reacq::testing
