# Tests of the clients (client/): the planner's language library and its corpus, the tablet
# in a real browser, and the guided tour end to end.
if(NOT EXISTS ${PROJECT_SOURCE_DIR}/client/CMakeLists.txt)
  message(STATUS "tests/client: client/ is not built; skipping its tests")
  return()
endif()

reacq_test(planner_test SOURCES planner_test.cc DEPS reacq_planner LABELS client)
reacq_test(planner_corpus_test SOURCES planner_corpus_test.cc DEPS reacq_planner LABELS client)
