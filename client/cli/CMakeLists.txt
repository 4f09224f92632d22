# client/cli: reacqctl, the command-line client of reacq-server (teach, detect, list, get, query,
# rename, delete, info, register-camera, watch, health). The commands live in a library so that
# tests can run them in-process against an in-process server.
find_package(gRPC CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

reacq_library(reacq_cli SOURCES reacqctl.cc
  DEPS reacq_proto reacq_client_common gRPC::grpc++ nlohmann_json::nlohmann_json
  PRIVATE_DEPS reacq_camera reacq_viz opencv_imgcodecs opencv_imgproc)

reacq_program(reacqctl SOURCES main.cc DEPS reacq_cli)
