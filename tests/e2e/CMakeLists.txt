# tests/e2e: end to end with the real binaries (reacq-server, reacqctl): a temporary database on
# a free port, teach/stream through reacqctl, kill -9, restart, reacquire. Label: e2e. The cases
# on the shared data skip with a message when REACQ_DATA_DIR holds none.
find_package(SQLite3 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# Warped copies of an image (scripts/demo.sh, and the samples case below). Not installed.
add_executable(reacq-make-warps make_warps_main.cc)
target_compile_options(reacq-make-warps PRIVATE ${REACQ_WARNINGS})
target_link_libraries(reacq-make-warps PRIVATE opencv_imgcodecs opencv_imgproc)

reacq_test(reacq_e2e_test SOURCES restart_e2e_test.cc
  DEPS reacq_server_testutil SQLite::SQLite3 nlohmann_json::nlohmann_json LABELS e2e)
target_compile_definitions(reacq_e2e_test PRIVATE
  REACQ_SERVER_BIN="$<TARGET_FILE:reacq-server>"
  REACQCTL_BIN="$<TARGET_FILE:reacqctl>"
  REACQ_MAKE_WARPS_BIN="$<TARGET_FILE:reacq-make-warps>")
add_dependencies(reacq_e2e_test reacq-server reacqctl reacq-make-warps)

# TLS, tokens and the tablet's guards with the real binaries and certificates made by openssl at
# test time (scripts/make-dev-certs.sh).
add_test(NAME security_e2e_test
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/security_e2e_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(security_e2e_test PROPERTIES LABELS e2e TIMEOUT 300)

# Crash injection: kill -9 at random moments during teach/augmentation/rename/delete. 8 trials
# in the default run; the entry labelled `long` runs 100 (scripts/test.sh skips `long` unless
# REACQ_LONG=1).
reacq_test(reacq_crash_e2e_test SOURCES crash_e2e_test.cc
  DEPS reacq_server_testutil SQLite::SQLite3 LABELS e2e)
target_compile_definitions(reacq_crash_e2e_test PRIVATE
  REACQ_SERVER_BIN="$<TARGET_FILE:reacq-server>")
add_dependencies(reacq_crash_e2e_test reacq-server)
add_test(NAME crash_e2e_100_trials COMMAND reacq_crash_e2e_test)
set_tests_properties(crash_e2e_100_trials PROPERTIES LABELS long ENVIRONMENT REACQ_CRASH_TRIALS=100
  TIMEOUT 3600)

# Bounded memory at the heaviest legal load: max-size frames on every stream plus Teach.
reacq_test(reacq_load_e2e_test SOURCES load_e2e_test.cc DEPS reacq_server_testutil LABELS e2e)
target_compile_definitions(reacq_load_e2e_test PRIVATE
  REACQ_SERVER_BIN="$<TARGET_FILE:reacq-server>")
add_dependencies(reacq_load_e2e_test reacq-server)
