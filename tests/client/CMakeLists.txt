# Tests of the clients (client/): the planner's language library and its corpus, the tablet
# in a real browser, and the guided tour end to end.
if(NOT EXISTS ${PROJECT_SOURCE_DIR}/client/CMakeLists.txt)
  message(STATUS "tests/client: client/ is not built; skipping its tests")
  return()
endif()

reacq_test(client_common_test SOURCES client_common_test.cc DEPS reacq_client_common LABELS unit)
reacq_test(planner_test SOURCES planner_test.cc DEPS reacq_planner LABELS client)
reacq_test(planner_corpus_test SOURCES planner_corpus_test.cc DEPS reacq_planner LABELS client)
reacq_test(planner_syntax_test SOURCES planner_syntax_test.cc DEPS reacq_planner LABELS client)
reacq_test(stream_source_test SOURCES stream_source_test.cc
  DEPS reacq_stream_source opencv_imgcodecs LABELS client)

# The guided tour, end to end with the real binaries on real frames.
find_package(nlohmann_json 3 REQUIRED)
reacq_test(guided_tour_test SOURCES guided_tour_test.cc
  DEPS reacq_geometry nlohmann_json::nlohmann_json opencv_imgproc LABELS e2e)
target_compile_definitions(guided_tour_test PRIVATE REACQ_BINARY_DIR="${PROJECT_BINARY_DIR}")

# The tablet page in a real browser (Debian's chromium + playwright-core); skipped (77) when
# chromium or node is absent.
add_test(NAME tablet_browser_test
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/browser_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR}
          ${REACQ_DATA_DIR})
set_tests_properties(tablet_browser_test PROPERTIES LABELS browser SKIP_RETURN_CODE 77 TIMEOUT 600)

# client/common: one JSON form of each message across reacqctl, reacq-plan, reacq-stream and the
# tablet's API, against a real reacq-server; one set of exit codes, documented in every --help.
add_test(NAME client_json_shape_test
  COMMAND ${REACQ_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/json_shape_test.py ${PROJECT_BINARY_DIR}
          ${PROJECT_SOURCE_DIR})
add_test(NAME client_exit_codes_test
  COMMAND ${REACQ_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/exit_codes_test.py ${PROJECT_BINARY_DIR}
          ${PROJECT_SOURCE_DIR})
set_tests_properties(client_json_shape_test client_exit_codes_test PROPERTIES LABELS client
  TIMEOUT 300)

# The tablet gateway under hostile HTTP clients (issue 32): header flood, 1 GB chunked body, idle
# and slowloris sockets, DNS rebinding, cross-site POSTs, login backoff, bad users files.
add_test(NAME tablet_hostile_test
  COMMAND ${REACQ_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/tablet_hostile_test.py ${PROJECT_BINARY_DIR}
          ${PROJECT_SOURCE_DIR})
set_tests_properties(tablet_hostile_test PROPERTIES LABELS client TIMEOUT 300)
