# core/: the vision library. Layers, each depending only on the ones above it in this file.
# No gRPC, Protobuf or SQL here.
reacq_library(reacq_common SOURCES common/status.cc common/allocator.cc common/clock.cc common/text.cc
  common/rpc_codes.cc common/numbers.cc)
# The flags layer of every program (core/common/flags.h): CLI11, header-only (libcli11-dev).
find_package(CLI11 CONFIG REQUIRED)
reacq_library(reacq_flags SOURCES common/flags.cc DEPS reacq_common CLI11::CLI11)
reacq_library(reacq_camera SOURCES camera/camera.cc DEPS reacq_common opencv_core PRIVATE_DEPS opencv_calib3d)
reacq_library(reacq_geometry SOURCES geometry/polygon.cc geometry/homography.cc
  DEPS reacq_camera opencv_core PRIVATE_DEPS Eigen3::Eigen opencv_imgproc)
reacq_library(reacq_features SOURCES features/features.cc
  DEPS reacq_geometry opencv_core PRIVATE_DEPS opencv_imgproc opencv_imgcodecs opencv_features2d)
reacq_library(reacq_matching SOURCES matching/matcher.cc matching/index.cc matching/guided.cc
  DEPS reacq_features PRIVATE_DEPS Eigen3::Eigen)
reacq_library(reacq_model SOURCES model/model.cc model/serialize.cc DEPS reacq_geometry)
reacq_library(reacq_reasoning SOURCES reasoning/reasoning.cc DEPS reacq_geometry)
reacq_library(reacq_augmentation SOURCES augmentation/augmentation.cc DEPS reacq_model reacq_reasoning)
reacq_library(reacq_tracking SOURCES tracking/track.cc tracking/backend.cc DEPS reacq_geometry opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_video opencv_calib3d spdlog::spdlog)
# The CSRT track backend needs opencv_contrib's tracking module (libopencv-contrib-dev, which
# scripts/install-deps.sh installs); without it only the Lucas-Kanade backend exists.
if(OpenCV_tracking_FOUND AND TARGET opencv_tracking)
  target_link_libraries(reacq_tracking PRIVATE opencv_tracking)
  target_compile_definitions(reacq_tracking PRIVATE REACQ_HAVE_CV_TRACKING=1)
endif()
reacq_library(reacq_store SOURCES store/memory_store.cc store/write_behind.cc
  DEPS reacq_model reacq_camera Threads::Threads PRIVATE_DEPS spdlog::spdlog)
reacq_library(reacq_engine SOURCES engine/options.cc engine/reacquirer.cc engine/verification.cc
  engine/global_matching.cc engine/guided_matching.cc engine/multiple_view.cc
  engine/track_manager.cc engine/growth_policy.cc engine/object_registry.cc
  DEPS reacq_features reacq_matching reacq_augmentation reacq_tracking reacq_store Threads::Threads
  PRIVATE_DEPS spdlog::spdlog)

reacq_library(reacq_viz SOURCES viz/annotate.cc DEPS reacq_geometry PRIVATE_DEPS opencv_imgproc)

# The engine's command-line tool (teach on one image, detect in others, no server): a developer
# tool, built but not installed.
add_executable(reacq-detect-image tools/detect_image_main.cc)
target_compile_options(reacq-detect-image PRIVATE ${REACQ_WARNINGS})
target_link_libraries(reacq-detect-image PRIVATE reacq_engine reacq_viz opencv_imgcodecs)
