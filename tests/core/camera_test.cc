// core/camera: pinhole + OpenCV distortion; undistort/distort round trips; the ideal camera;
// agreement with OpenCV's own projection; calibration files.
#include "core/camera/camera.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/persistence.hpp>

#include "tests/testlib/status_matchers.h"

namespace reacq {
namespace {

using ::reacq::testing::StatusIs;
using ::testing::HasSubstr;

struct Lens {
  const char* name;
  CameraCalibration camera;
};

CameraCalibration MakeCamera(double k1, double k2, double p1, double p2, double k3) {
  CameraCalibration c;
  c.fx = 520.0;
  c.fy = 515.0;
  c.cx = 322.5;
  c.cy = 238.0;
  c.distortion = {k1, k2, p1, p2, k3};
  return c;
}

// Realistic lenses: a mild webcam, a wide-angle (barrel, like the paper's robot), a pincushion
// tele, one with strong tangential terms.
std::vector<Lens> Lenses() {
  return {{"webcam", MakeCamera(-0.08, 0.02, 0.0005, -0.0003, 0.0)},
          {"wide_angle", MakeCamera(-0.32, 0.12, 0.001, -0.0008, -0.02)},
          {"pincushion", MakeCamera(0.12, -0.05, 0.0, 0.0, 0.01)},
          {"tangential", MakeCamera(-0.2, 0.05, 0.004, -0.003, 0.0)}};
}

std::vector<cv::Point2d> Grid640x480() {
  std::vector<cv::Point2d> pts;
  for (double y = 0; y <= 479; y += 31.9) {
    for (double x = 0; x <= 639; x += 31.9) pts.emplace_back(x, y);
  }
  pts.emplace_back(0, 0);
  pts.emplace_back(639, 479);
  pts.emplace_back(639, 0);
  pts.emplace_back(0, 479);
  return pts;
}

class LensTest : public ::testing::TestWithParam<Lens> {};

TEST_P(LensTest, UndistortOfDistortIsIdentityWithinMicroPixel) {
  const CameraCalibration& cam = GetParam().camera;
  ASSERT_TRUE(cam.HasDistortion());
  double worst = 0;
  for (const cv::Point2d& p : Grid640x480()) {
    const cv::Point2d back = UndistortPoint(cam, DistortPoint(cam, p));
    worst = std::max(worst, cv::norm(back - p));
  }
  EXPECT_LT(worst, 1e-6) << GetParam().name;
}

TEST_P(LensTest, DistortOfUndistortIsIdentityWithinMicroPixel) {
  // The observed frame points are undistorted, then the model re-distorts: both directions.
  const CameraCalibration& cam = GetParam().camera;
  double worst = 0;
  for (const cv::Point2d& p : Grid640x480()) {
    const cv::Point2d back = DistortPoint(cam, UndistortPoint(cam, p));
    worst = std::max(worst, cv::norm(back - p));
  }
  EXPECT_LT(worst, 1e-6) << GetParam().name;
}

TEST_P(LensTest, DistortMatchesOpenCvProjectPoints) {
  const CameraCalibration& cam = GetParam().camera;
  const cv::Mat k = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  const cv::Mat d = (cv::Mat_<double>(1, 5) << cam.distortion[0], cam.distortion[1],
                     cam.distortion[2], cam.distortion[3], cam.distortion[4]);
  const std::vector<cv::Point2d> pts = Grid640x480();
  std::vector<cv::Point3d> rays;
  for (const auto& p : pts) rays.emplace_back((p.x - cam.cx) / cam.fx, (p.y - cam.cy) / cam.fy, 1);
  std::vector<cv::Point2d> expected;
  cv::projectPoints(rays, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), k, d, expected);
  const std::vector<cv::Point2d> got = DistortPoints(cam, pts);
  ASSERT_EQ(got.size(), expected.size());
  for (size_t i = 0; i < got.size(); ++i) {
    EXPECT_LT(cv::norm(got[i] - expected[i]), 1e-7) << GetParam().name << " at " << pts[i];
  }
}

TEST_P(LensTest, DistortionMovesCornersByRealisticAmounts) {
  // A sanity check on the lenses themselves: the corners move by pixels, the centre does not.
  const CameraCalibration& cam = GetParam().camera;
  const cv::Point2d centre(cam.cx, cam.cy);
  EXPECT_LT(cv::norm(DistortPoint(cam, centre) - centre), 1e-9);
  EXPECT_GT(cv::norm(DistortPoint(cam, {0, 0}) - cv::Point2d(0, 0)), 1.0);
}

INSTANTIATE_TEST_SUITE_P(Lenses, LensTest, ::testing::ValuesIn(Lenses()),
                         [](const ::testing::TestParamInfo<Lens>& param_info) {
                           return std::string(param_info.param.name);
                         });

TEST(CameraTest, IdealCameraIsIdentity) {
  const CameraCalibration ideal;
  EXPECT_TRUE(ideal.IsIdeal());
  EXPECT_FALSE(ideal.HasDistortion());
  EXPECT_OK(ideal.Check());
  for (const cv::Point2d& p : Grid640x480()) {
    EXPECT_EQ(UndistortPoint(ideal, p), p);
    EXPECT_EQ(DistortPoint(ideal, p), p);
  }
  const std::vector<cv::Point2d> pts = {{1.5, 2.25}, {-3, 700}};
  EXPECT_EQ(UndistortPoints(ideal, pts), pts);
  EXPECT_EQ(DistortPoints(ideal, pts), pts);
}

TEST(CameraTest, PinholeWithoutDistortionIsIdentity) {
  CameraCalibration cam = MakeCamera(0, 0, 0, 0, 0);
  EXPECT_FALSE(cam.IsIdeal());
  EXPECT_FALSE(cam.HasDistortion());
  const cv::Point2d p(12.5, 400.25);
  EXPECT_LT(cv::norm(UndistortPoint(cam, p) - p), 1e-12);
  EXPECT_LT(cv::norm(DistortPoint(cam, p) - p), 1e-12);
}

TEST(CameraTest, VectorFormsAgreeWithPointForms) {
  const CameraCalibration cam = Lenses()[1].camera;
  const std::vector<cv::Point2d> pts = Grid640x480();
  const std::vector<cv::Point2d> u = UndistortPoints(cam, pts);
  const std::vector<cv::Point2d> d = DistortPoints(cam, pts);
  ASSERT_EQ(u.size(), pts.size());
  ASSERT_EQ(d.size(), pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    EXPECT_EQ(u[i], UndistortPoint(cam, pts[i]));
    EXPECT_EQ(d[i], DistortPoint(cam, pts[i]));
  }
}

TEST(CameraTest, CheckRejectsNonFiniteValues) {
  CameraCalibration cam = MakeCamera(-0.1, 0, 0, 0, 0);
  cam.distortion[1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(cam.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("finite")));
  cam = MakeCamera(0, 0, 0, 0, 0);
  cam.cx = std::numeric_limits<double>::infinity();
  EXPECT_THAT(cam.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("finite")));
}

TEST(CameraTest, CheckRejectsNonPositiveFocalLength) {
  CameraCalibration cam = MakeCamera(0, 0, 0, 0, 0);
  cam.fx = -500;
  EXPECT_THAT(cam.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("fx")));
  cam = MakeCamera(0, 0, 0, 0, 0);
  cam.fy = 0;
  EXPECT_THAT(cam.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("fy")));
}

TEST(CameraTest, CheckRejectsDistortionWithoutIntrinsics) {
  CameraCalibration cam;
  cam.distortion[0] = -0.2;
  EXPECT_THAT(cam.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("distortion")));
}

class CalibrationFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = ::testing::TempDir() + "reacq_camera_test_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".yaml";
  }
  void TearDown() override { std::remove(path_.c_str()); }
  std::string path_;
};

TEST_F(CalibrationFileTest, LoadsCameraMatrixAndFiveCoefficients) {
  {
    cv::FileStorage fs(path_, cv::FileStorage::WRITE);
    fs << "camera_matrix" << (cv::Mat_<double>(3, 3) << 500, 0, 320, 0, 510, 240, 0, 0, 1);
    fs << "distortion_coefficients" << (cv::Mat_<double>(1, 5) << -0.3, 0.1, 0.001, 0.002, -0.01);
  }
  StatusOr<CameraCalibration> cam = LoadCalibrationFile(path_);
  ASSERT_OK(cam);
  EXPECT_EQ(cam->fx, 500);
  EXPECT_EQ(cam->fy, 510);
  EXPECT_EQ(cam->cx, 320);
  EXPECT_EQ(cam->cy, 240);
  EXPECT_EQ(cam->distortion[0], -0.3);
  EXPECT_EQ(cam->distortion[1], 0.1);
  EXPECT_EQ(cam->distortion[2], 0.001);
  EXPECT_EQ(cam->distortion[3], 0.002);
  EXPECT_EQ(cam->distortion[4], -0.01);
}

TEST_F(CalibrationFileTest, FourCoefficientsLeaveK3Zero) {
  {
    cv::FileStorage fs(path_, cv::FileStorage::WRITE);
    fs << "camera_matrix" << (cv::Mat_<double>(3, 3) << 500, 0, 320, 0, 500, 240, 0, 0, 1);
    fs << "distortion_coefficients" << (cv::Mat_<double>(1, 4) << -0.3, 0.1, 0.001, 0.002);
  }
  StatusOr<CameraCalibration> cam = LoadCalibrationFile(path_);
  ASSERT_OK(cam);
  EXPECT_EQ(cam->distortion[3], 0.002);
  EXPECT_EQ(cam->distortion[4], 0.0);
}

TEST_F(CalibrationFileTest, MissingFileIsNotFound) {
  EXPECT_THAT(LoadCalibrationFile(path_ + ".absent"),
              StatusIs(StatusCode::kNotFound, HasSubstr(".absent")));
}

TEST_F(CalibrationFileTest, MissingCameraMatrixIsInvalid) {
  {
    cv::FileStorage fs(path_, cv::FileStorage::WRITE);
    fs << "something_else" << 3;
  }
  EXPECT_THAT(LoadCalibrationFile(path_),
              StatusIs(StatusCode::kInvalidArgument, HasSubstr("camera_matrix")));
}

TEST_F(CalibrationFileTest, WrongShapeCameraMatrixIsInvalid) {
  {
    cv::FileStorage fs(path_, cv::FileStorage::WRITE);
    fs << "camera_matrix" << (cv::Mat_<double>(2, 2) << 500, 0, 0, 500);
  }
  EXPECT_THAT(LoadCalibrationFile(path_),
              StatusIs(StatusCode::kInvalidArgument, HasSubstr("3x3")));
}

TEST_F(CalibrationFileTest, GarbageFileIsAnErrorNotACrash) {
  {
    FILE* f = std::fopen(path_.c_str(), "w");
    ASSERT_NE(f, nullptr);
    std::fputs("%YAML:1.0\n camera_matrix: [ this is : not { valid\n", f);
    std::fclose(f);
  }
  StatusOr<CameraCalibration> cam = LoadCalibrationFile(path_);
  EXPECT_FALSE(cam.ok());
  EXPECT_THAT(cam.status().code(), ::testing::AnyOf(StatusCode::kInvalidArgument,
                                                    StatusCode::kNotFound));
}

}  // namespace
}  // namespace reacq
