# reacq-bench (issue 6): the per-frame cost of the engine against SIFT extraction, memory per
# view, database load time, and frames/s through reacq-server over loopback. A measurement, not
# a test: the ctest below runs the short version (--quick) and checks only that it ran and
# printed well-formed JSON with the issue's keys, never a timing.
find_package(nlohmann_json 3 REQUIRED)

reacq_program(reacq-bench
  SOURCES bench_main.cc bench_data.cc bench_fps.cc
  DEPS reacq_engine reacq_store reacq_flags opencv_imgcodecs opencv_imgproc
       nlohmann_json::nlohmann_json
       spdlog::spdlog Threads::Threads)
target_compile_definitions(reacq-bench PRIVATE REACQ_DATA_DIR="${REACQ_DATA_DIR}"
                                               REACQ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The server parts need the server library and its SQLite store, whose directory is added after
# tests/: decide at the end of the top-level directory, when every target exists.
set(REACQ_BENCH_DIR ${CMAKE_CURRENT_SOURCE_DIR} CACHE INTERNAL "tests/bench sources")
function(reacq_bench_attach_server)
  set(server_lib "")
  foreach(candidate reacq_server reacq_server_lib reacq_service)
    if(TARGET ${candidate} AND NOT server_lib)
      set(server_lib ${candidate})
    endif()
  endforeach()
  set(store_lib "")
  foreach(candidate reacq_sqlite_store reacq_server_store reacq_store_sqlite reacq_sqlite)
    if(TARGET ${candidate} AND NOT store_lib)
      set(store_lib ${candidate})
    endif()
  endforeach()
  if(server_lib AND TARGET reacq_proto)
    message(STATUS "reacq-bench: server figures through ${server_lib} (store: ${store_lib})")
    target_sources(reacq-bench PRIVATE ${REACQ_BENCH_DIR}/bench_server.cc
                                       ${REACQ_BENCH_DIR}/bench_soak.cc
                                       ${REACQ_BENCH_DIR}/bench_store.cc)
    target_link_libraries(reacq-bench PRIVATE ${server_lib} ${store_lib} reacq_proto)
    if(TARGET reacq-server)
      target_compile_definitions(reacq-bench PRIVATE
        REACQ_SERVER_BIN="$<TARGET_FILE:reacq-server>")
    endif()
  else()
    message(STATUS "reacq-bench: no server library in this build; server figures unavailable")
    target_sources(reacq-bench PRIVATE ${REACQ_BENCH_DIR}/bench_server_stub.cc)
  endif()
endfunction()
cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL reacq_bench_attach_server)

if(NOT REACQ_BUILD_TESTS)
  return()
endif()
add_test(NAME reacq_bench_quick
  COMMAND ${CMAKE_COMMAND} -DBENCH=$<TARGET_FILE:reacq-bench> -DDATA=${REACQ_DATA_DIR}
          -DOUT=${CMAKE_CURRENT_BINARY_DIR}/bench-quick.json
          -P ${CMAKE_CURRENT_SOURCE_DIR}/check_quick.cmake)
set_tests_properties(reacq_bench_quick PROPERTIES LABELS bench TIMEOUT 300 PROCESSORS 2
  SKIP_REGULAR_EXPRESSION "reacq-bench: skipped")

# The sustained-load soak (issue 12): `reacq-bench --soak 1` against a real reacq-server process,
# 8 streams x 2 Hz for one minute; fails when a frame is unaccounted for or the server's RSS
# leaves +-10% of its value 20 s after a warm-up (bench_soak.cc). Both cores: it runs alone.
add_test(NAME reacq_soak_1min
  COMMAND reacq-bench --soak 1 --data ${REACQ_DATA_DIR})
set_tests_properties(reacq_soak_1min PROPERTIES LABELS soak TIMEOUT 600 PROCESSORS 2
  SKIP_REGULAR_EXPRESSION "reacq-bench: skipped")
