# client/planner: reacq-plan, natural-language commands grounded against the server's objects.
# The language library (parsing + grounding) has no gRPC dependency, so that the planner
# corpus test (tests/client) runs on it directly.
reacq_library(reacq_planner SOURCES language.cc grounding.cc DEPS reacq_common)
