# core/: the vision library. Layers, each depending only on the ones above it in this file.
# No gRPC, Protobuf or SQL here.
reacq_library(reacq_common SOURCES common/status.cc)
reacq_library(reacq_camera SOURCES camera/camera.cc DEPS reacq_common opencv_core PRIVATE_DEPS opencv_calib3d)
reacq_library(reacq_geometry SOURCES geometry/polygon.cc geometry/homography.cc
  DEPS reacq_camera opencv_core PRIVATE_DEPS Eigen3::Eigen opencv_imgproc)
reacq_library(reacq_features SOURCES features/features.cc
  DEPS reacq_geometry opencv_core PRIVATE_DEPS opencv_imgproc opencv_imgcodecs opencv_features2d)
reacq_library(reacq_matching SOURCES matching/matcher.cc
  DEPS reacq_features PRIVATE_DEPS Eigen3::Eigen)
reacq_library(reacq_model SOURCES model/model.cc model/serialize.cc DEPS reacq_geometry)
reacq_library(reacq_reasoning SOURCES reasoning/reasoning.cc DEPS reacq_geometry)
reacq_library(reacq_augmentation SOURCES augmentation/augmentation.cc DEPS reacq_model reacq_reasoning)
reacq_library(reacq_store SOURCES store/memory_store.cc DEPS reacq_model)
reacq_library(reacq_engine SOURCES engine/options.cc engine/reacquirer.cc
  DEPS reacq_features reacq_matching reacq_augmentation reacq_store Threads::Threads
  PRIVATE_DEPS spdlog::spdlog)

# The engine's command-line tool: teach from one image, detect in others.
reacq_program(reacq-detect-image SOURCES tools/detect_image_main.cc
  DEPS reacq_engine opencv_imgcodecs opencv_imgproc)
