// Seeded synthetic scenes with a known ground truth, for the core unit tests (and later the
// eval and bench tools): a procedurally textured plane warped by a known homography into a
// cluttered frame, with optional noise, blur, brightness/contrast change, a look-alike distractor
// (the same texture elsewhere under another homography) and a different-texture distractor.
//
// Coordinates. "Texture px" are pixels of the texture image at its native resolution. A teach
// frame shows the texture fronto-parallel at a known scale and offset (teach_from_texture), so
// the gesture exists both in texture px and in teach-frame px. A detection frame is rendered
// with a known frame_from_texture; the polygon the engine must report is therefore
// Apply(frame_from_texture, gesture_texture) (or, equivalently,
// Apply(frame_from_texture * texture_from_teach, gesture_teach)).
//
// Everything is generated from seeds (no files); the same options give the same pixels.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera/camera.h"
#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"

namespace reacq::testing {

// A procedural texture rich in SIFT structure at several scales: a low-frequency shaded
// background, then blobs, ellipses, rotated rectangles, lines and text-like glyph strings from
// large to small (the smallest only resolvable when the texture is seen close up). BGR, 8-bit.
cv::Mat MakeTexture(int width, int height, uint64_t seed);

// The engine tests' object: the kObjectTextureWidth x kObjectTextureHeight texture of `seed`
// (MakeTexture) and its default gesture, each made once per process and shared.
inline constexpr int kObjectTextureWidth = 600, kObjectTextureHeight = 450;
const cv::Mat& ObjectTexture(uint64_t seed = 1);
const Polygon& ObjectGesture();

// A flat, featureless image (for "too few keypoints" tests), BGR.
cv::Mat MakeFlatImage(int width, int height, int grey = 128);

// Homography that scales by `scale` and rotates by `rotation_deg` (counter-clockwise on screen,
// i.e. y down) about `texture_center`, placing it at `frame_center`.
Homography SimilarityAbout(double scale, double rotation_deg, const cv::Point2d& texture_center,
                           const cv::Point2d& frame_center);
// The plane seen fronto-parallel at `center` turned about its own vertical (yaw_deg) and
// horizontal (pitch_deg) axes through that point, for a pinhole of focal length `focal_px`: a
// perspective foreshortening that keeps `center` fixed.
Homography TiltAbout(double yaw_deg, double pitch_deg, double focal_px, const cv::Point2d& center);
Homography Translation(double dx, double dy);

// Renders `texture` into `frame` (in place) through `frame_from_texture`, anti-aliased: the
// texture is low-pass filtered for the minification the homography implies, and the plane's
// edges are blended with a warped coverage mask.
void RenderPlane(const cv::Mat& texture, const Homography& frame_from_texture, cv::Mat* frame);

struct PhotometricOptions {
  double noise_sigma = 0.0;  // additive Gaussian noise, grey levels
  double blur_sigma = 0.0;   // Gaussian blur of the whole frame, px (0 = none)
  double contrast = 1.0;     // out = contrast * in + brightness
  double brightness = 0.0;   // grey levels
};
// Applies blur, then contrast/brightness, then noise (seeded), saturating to 8 bits.
void ApplyPhotometric(const PhotometricOptions& options, uint64_t seed, cv::Mat* frame);

// The default lasso-like gesture on a texture: a convex hexagon inset in the texture rectangle,
// texture px, clockwise on screen.
Polygon DefaultGesture(int texture_width, int texture_height);

struct TeachFrameOptions {
  int frame_width = 640;
  int frame_height = 480;
  // Texture -> teach frame: scale about the texture's centre, placed at the frame point below.
  double scale = 0.4;
  std::optional<cv::Point2d> center;  // default: frame centre
  uint64_t clutter_seed = 1001;
  PhotometricOptions photometric;
  uint64_t noise_seed = 1;
};

struct TeachFrame {
  cv::Mat image;
  Homography teach_from_texture = Homography::eye();
  Polygon gesture_texture;  // texture px
  Polygon gesture_teach;    // teach-frame px: what Teach(frame, polygon) is called with
};

// The texture shown fronto-parallel (a similarity, no rotation) over clutter.
TeachFrame MakeTeachFrame(const cv::Mat& texture, const Polygon& gesture_texture,
                          const TeachFrameOptions& options);

struct Distractor {
  cv::Mat texture;  // the same texture for a look-alike, another one for a different object
  Homography frame_from_texture = Homography::eye();
};

struct SceneOptions {
  int frame_width = 640;
  int frame_height = 480;
  Homography frame_from_texture = Homography::eye();
  uint64_t clutter_seed = 2002;
  PhotometricOptions photometric;
  uint64_t noise_seed = 2;
  std::vector<Distractor> distractors;  // rendered before the object (the object is on top)
  // When set, the rendered (ideal) frame is distorted with this camera: a pixel p of the output
  // shows the ideal frame at UndistortPoint(camera, p). Ground truth then lives in undistorted px.
  std::optional<CameraCalibration> camera;
};

struct Scene {
  cv::Mat image;
  Homography frame_from_texture = Homography::eye();  // undistorted frame px <- texture px
  Polygon gesture_texture;
  // The gesture as it must be reported, observed frame px (distorted when a camera is given).
  Polygon true_polygon;
  std::vector<Polygon> distractor_polygons;  // each distractor's gesture in the frame
};

// The object's texture over seeded clutter, with distractors, photometric changes and optional
// lens distortion. `gesture_texture` is the gesture to project into the frame for the ground truth.
Scene MakeScene(const cv::Mat& texture, const Polygon& gesture_texture, const SceneOptions& options);

// Clutter: another seeded texture filling the frame (plenty of SIFT keypoints that belong to no
// object).
cv::Mat MakeClutter(int width, int height, uint64_t seed);

// Per-corner distances, px, between a reported polygon and the truth (same vertex order).
// A size mismatch yields an empty vector.
std::vector<double> CornerErrors(const Polygon& reported, const Polygon& truth);
// Mean / max of CornerErrors; +infinity when the sizes differ or either is empty.
double MeanCornerError(const Polygon& reported, const Polygon& truth);
double MaxCornerError(const Polygon& reported, const Polygon& truth);
// Corner error of a homography: mean distance between Apply(estimated, p) and Apply(truth, p)
// over the polygon's vertices, px.
double HomographyCornerError(const Homography& estimated, const Homography& truth,
                             const Polygon& polygon);

// Text form of a polygon, "(x, y) (x, y) ...", for failure messages and logs.
std::string ToString(const Polygon& polygon);

// A synthetic approach: the camera closes in on the object, so its scale grows geometrically
// from start_scale to end_scale (relative to the teach view) over num_frames, with small seeded
// rotation and translation drift, noise, and optionally blur that is stronger at distance
// (defocus / motion at low resolution).
struct ApproachOptions {
  int num_frames = 40;
  double start_scale = 1.0;  // relative to the teach view's scale
  double end_scale = 4.0;
  double max_rotation_drift_deg = 6.0;     // bound of the rotation random walk
  double max_translation_drift_px = 25.0;  // bound of the translation random walk
  // Out-of-plane turn of the viewing direction, growing linearly from 0 to end_yaw_deg over the
  // approach (the robot's path curves around the object): a perspective change on top of scale.
  double end_yaw_deg = 0.0;
  double focal_px = 600.0;  // pinhole focal length for the turn, px
  double noise_sigma = 3.0;
  double blur_sigma_far = 0.0;   // blur at start_scale, px
  double blur_sigma_near = 0.0;  // blur at end_scale, px (linear in frame index between)
  uint64_t seed = 77;
  int frame_width = 640;
  int frame_height = 480;
};

struct ApproachStep {
  double relative_scale = 1.0;  // linear scale relative to the teach view
  Homography frame_from_texture = Homography::eye();
  double blur_sigma = 0.0;
};

// The frame-by-frame geometry of the approach. `teach_scale` is TeachFrameOptions::scale and
// `texture_size` the texture's size; the object stays centred up to the drift.
std::vector<ApproachStep> PlanApproach(const cv::Size& texture_size, double teach_scale,
                                       const ApproachOptions& options);
// Renders step `index` of a plan (clutter and noise seeded by options.seed and index).
Scene RenderApproachFrame(const cv::Mat& texture, const Polygon& gesture_texture,
                          const ApproachStep& step, int index, const ApproachOptions& options);

}  // namespace reacq::testing
