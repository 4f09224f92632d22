# client/planner: reacq-plan, natural-language commands grounded against the server's objects.
# The language library (parsing + grounding) has no gRPC dependency, so that the planner
# corpus test (tests/client) runs on it directly.
reacq_library(reacq_planner SOURCES language.cc grounding.cc plan.cc DEPS reacq_common)

if(TARGET reacq_proto)
  find_package(nlohmann_json 3 REQUIRED)
  reacq_program(reacq-plan SOURCES plan_main.cc
    DEPS reacq_planner reacq_proto reacq_client_common nlohmann_json::nlohmann_json Threads::Threads)
endif()
