# Unit tests, one file per core unit, on seeded synthetic scenes (tests/testlib) with a known
# ground truth; real_images_test runs on the shared Oxford sequences when they are present.
reacq_test(flags_test SOURCES flags_test.cc DEPS reacq_flags LABELS unit)
reacq_test(camera_test SOURCES camera_test.cc
  DEPS reacq_camera reacq_testlib opencv_calib3d LABELS unit)
reacq_test(polygon_test SOURCES polygon_test.cc DEPS reacq_geometry reacq_testlib LABELS unit)
reacq_test(homography_test SOURCES homography_test.cc DEPS reacq_geometry reacq_testlib LABELS unit)
reacq_test(features_test SOURCES features_test.cc
  DEPS reacq_features reacq_testlib opencv_imgcodecs opencv_imgproc LABELS unit)
reacq_test(matcher_test SOURCES matcher_test.cc DEPS reacq_matching reacq_testlib LABELS unit)
reacq_test(memory_store_test SOURCES memory_store_test.cc DEPS reacq_store reacq_testlib LABELS unit)
reacq_test(write_behind_test SOURCES write_behind_test.cc DEPS reacq_store reacq_testlib LABELS unit)
reacq_test(model_test SOURCES model_test.cc DEPS reacq_model reacq_testlib LABELS unit)
reacq_test(reasoning_test SOURCES reasoning_test.cc DEPS reacq_reasoning reacq_testlib LABELS unit)
reacq_test(augmentation_test SOURCES augmentation_test.cc
  DEPS reacq_augmentation reacq_testlib LABELS unit)
reacq_test(options_test SOURCES options_test.cc DEPS reacq_engine reacq_testlib LABELS unit)
target_compile_definitions(options_test PRIVATE REACQ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
reacq_test(engine_test SOURCES engine_test.cc DEPS reacq_engine reacq_testlib LABELS unit)
reacq_test(engine_augmentation_test SOURCES engine_augmentation_test.cc
  DEPS reacq_engine reacq_testlib LABELS unit)
reacq_test(real_images_test SOURCES real_images_test.cc
  DEPS reacq_engine reacq_testlib opencv_imgcodecs LABELS real_data)
reacq_test(index_test SOURCES index_test.cc DEPS reacq_matching reacq_testlib LABELS unit)
reacq_test(allocator_test SOURCES allocator_test.cc DEPS reacq_common LABELS unit)
reacq_test(clock_test SOURCES clock_test.cc DEPS reacq_common LABELS unit)
reacq_test(engine_external_test SOURCES engine_external_test.cc
  DEPS reacq_engine reacq_testlib LABELS unit)
reacq_test(track_test SOURCES track_test.cc
  DEPS reacq_tracking reacq_testlib opencv_imgproc LABELS unit)
reacq_test(engine_track_test SOURCES engine_track_test.cc
  DEPS reacq_engine reacq_testlib opencv_imgproc LABELS unit)
reacq_test(guided_test SOURCES guided_test.cc DEPS reacq_matching LABELS unit)
reacq_test(engine_stages_test SOURCES engine_stages_test.cc DEPS reacq_engine reacq_testlib LABELS unit)
