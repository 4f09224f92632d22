# The shared test library: seeded synthetic scenes with a known ground truth.
reacq_library(reacq_testlib SOURCES synthetic_scene.cc
  DEPS reacq_geometry opencv_core opencv_imgproc opencv_calib3d)

reacq_test(reacq_testlib_test SOURCES synthetic_scene_test.cc
  DEPS reacq_testlib opencv_features2d LABELS unit)
