# libFuzzer harnesses with ASan + UBSan (REACQ_FUZZ=ON, clang only), in a build of their own:
# scripts/fuzz.sh configures build-fuzz with clang++-14 and builds only these targets (and what
# they need: core, the proto, server/convert.cc and server/config.cc, not the gRPC service).
# Each harness is a ctest entry labelled `fuzz` running REACQ_FUZZ_SECONDS seconds on its seed
# corpus (tests/fuzz/corpus/<name>/, regression inputs included); new inputs go to the build.
find_package(SQLite3 REQUIRED)
set(REACQ_FUZZ_SECONDS 5 CACHE STRING "Seconds per harness in the ctest fuzz entries")

# config.cc parses `metrics_listen` with server/metrics_http.cc.
add_library(reacq_fuzz_server STATIC ${PROJECT_SOURCE_DIR}/server/convert.cc
                                     ${PROJECT_SOURCE_DIR}/server/config.cc
                                     ${PROJECT_SOURCE_DIR}/server/metrics_http.cc)
target_include_directories(reacq_fuzz_server PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
target_link_libraries(reacq_fuzz_server PUBLIC reacq_engine reacq_proto reacq_sqlite_store
                                               reacq_pg_store reacq_flags Threads::Threads
                                               opencv_imgcodecs opencv_imgproc spdlog::spdlog)

set(REACQ_FUZZ_HARNESSES request image polygon model config)
add_custom_target(fuzz_all)
foreach(h ${REACQ_FUZZ_HARNESSES})
  add_executable(fuzz_${h} fuzz_${h}.cc)
  target_link_libraries(fuzz_${h} PRIVATE reacq_fuzz_server)
  target_link_options(fuzz_${h} PRIVATE -fsanitize=fuzzer)
  add_dependencies(fuzz_all fuzz_${h})
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/work/${h})
  add_test(NAME fuzz_${h}
           COMMAND fuzz_${h} -max_total_time=${REACQ_FUZZ_SECONDS} -timeout=10
                   -rss_limit_mb=2048 -print_final_stats=1
                   ${CMAKE_CURRENT_BINARY_DIR}/work/${h} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${h})
  set_tests_properties(fuzz_${h} PROPERTIES LABELS fuzz TIMEOUT 300)
endforeach()

# Writes the seed corpora (run once; the seeds are checked in under corpus/).
add_executable(reacq-make-fuzz-seeds make_seeds_main.cc)
target_link_libraries(reacq-make-fuzz-seeds PRIVATE reacq_fuzz_server)
