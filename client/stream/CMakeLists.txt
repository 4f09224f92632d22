# client/stream: reacq-stream, frames from a video file, an image folder or glob, a camera device
# or a network stream -> the server's Detect stream; prints detections, writes annotated frames.
reacq_library(reacq_stream_source SOURCES source.cc
  DEPS reacq_common opencv_core PRIVATE_DEPS opencv_imgcodecs opencv_videoio)

if(TARGET reacq_proto)
  find_package(nlohmann_json 3 REQUIRED)
  reacq_program(reacq-stream SOURCES stream_main.cc
    DEPS reacq_stream_source reacq_proto reacq_client_common reacq_viz reacq_camera nlohmann_json::nlohmann_json
         opencv_imgcodecs opencv_imgproc opencv_videoio Threads::Threads)
endif()
