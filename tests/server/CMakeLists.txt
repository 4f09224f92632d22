# tests/server: the server's units (status mapping, conversion + validation, configuration,
# frame cache, SQLite store), the service through a real stub on an in-process server, and
# reacqctl's commands run in-process against it. Label: server.
find_package(gRPC CONFIG REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(ZLIB REQUIRED)

add_library(reacq_server_testutil STATIC test_util.cc)
target_include_directories(reacq_server_testutil PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
target_compile_options(reacq_server_testutil PRIVATE ${REACQ_WARNINGS})
target_compile_definitions(reacq_server_testutil PRIVATE REACQ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(reacq_server_testutil PUBLIC reacq_server opencv_imgcodecs opencv_imgproc
  PRIVATE ZLIB::ZLIB)

reacq_test(reacq_server_unit_test
  SOURCES status_mapping_test.cc convert_test.cc config_test.cc frame_cache_test.cc
  DEPS reacq_server_testutil LABELS server)
reacq_test(reacq_sqlite_store_test SOURCES sqlite_object_store_test.cc
  DEPS reacq_server_testutil reacq_pg_testutil SQLite::SQLite3 LABELS server)
reacq_test(reacq_server_test SOURCES server_test.cc
  DEPS reacq_server_testutil LABELS server)
reacq_test(reacqctl_test SOURCES reacqctl_test.cc
  DEPS reacq_server_testutil reacq_cli LABELS server)
# Tokens and scopes: the token file, the scope table, the start-up rules, and every RPC through
# a real server with no / detect / admin tokens.
reacq_test(reacq_auth_test SOURCES auth_test.cc
  DEPS reacq_server_testutil reacq_client_common LABELS server)

# Metrics: the exposition writer's rules (unit), and a scrape of a running reacq-server parsed
# with an independent parser (Debian's python3-prometheus-client) plus the format's line grammar.
reacq_test(reacq_metrics_test SOURCES metrics_test.cc DEPS reacq_server LABELS unit)
# A fleet server's full reload after the change log was pruned past it (server/store_sync).
reacq_test(reacq_store_sync_test SOURCES store_sync_test.cc
  DEPS reacq_server reacq_testlib LABELS server)
# The service's parts that had no tests of their own: the worker pool and the watch hub.
reacq_test(reacq_service_parts_test SOURCES worker_pool_test.cc watch_hub_test.cc
  DEPS reacq_server LABELS unit)
add_test(NAME reacq_metrics_scrape_test
  COMMAND ${REACQ_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/metrics_scrape_test.py ${PROJECT_BINARY_DIR}
          ${PROJECT_SOURCE_DIR})
set_tests_properties(reacq_metrics_scrape_test PROPERTIES LABELS server TIMEOUT 300)
add_test(NAME reacq_metrics_hostile_test
  COMMAND ${REACQ_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/metrics_hostile_test.py ${PROJECT_BINARY_DIR}
          ${PROJECT_SOURCE_DIR})
set_tests_properties(reacq_metrics_hostile_test PROPERTIES LABELS server TIMEOUT 300)
