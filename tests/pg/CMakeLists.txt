# tests/pg: PostgreSQL, a real server (no mock): the test cluster helper, the store's own cases
# (races between two servers, the change log and its follower, a lost connection), and two real
# reacq-servers on one database. The cases skip with a message only where PostgreSQL cannot be
# installed or started. Label: pg (the conformance cases shared with SQLite are in
# tests/server, label server).
find_package(PkgConfig REQUIRED)
pkg_check_modules(PQXX REQUIRED IMPORTED_TARGET libpqxx)

add_library(reacq_pg_testutil STATIC pg_test_util.cc)
target_include_directories(reacq_pg_testutil PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
target_compile_options(reacq_pg_testutil PRIVATE ${REACQ_WARNINGS})
target_compile_definitions(reacq_pg_testutil PRIVATE REACQ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(reacq_pg_testutil PUBLIC PkgConfig::PQXX)

reacq_test(reacq_pg_store_test SOURCES postgres_object_store_test.cc
  DEPS reacq_pg_store reacq_pg_testutil reacq_server_testutil LABELS pg)

reacq_test(reacq_fleet_e2e_test SOURCES fleet_e2e_test.cc
  DEPS reacq_pg_testutil reacq_server_testutil LABELS pg)
target_compile_definitions(reacq_fleet_e2e_test PRIVATE
  REACQ_SERVER_BIN="$<TARGET_FILE:reacq-server>")
add_dependencies(reacq_fleet_e2e_test reacq-server)

# reacq-server on a TLS-only PostgreSQL (ssl=on, the development certificates): sslmode=verify-full
# with the right CA serves, another CA and plain TCP are refused.
add_test(NAME reacq_pg_tls_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/pg_tls_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(reacq_pg_tls_test PROPERTIES LABELS pg TIMEOUT 300 SKIP_RETURN_CODE 77)

# A failover under two streaming servers: a hot standby made with pg_basebackup (synchronous),
# the primary stopped and the standby promoted while a Detect stream and a writer run.
add_test(NAME reacq_pg_failover_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/pg_failover_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(reacq_pg_failover_test PROPERTIES LABELS pg TIMEOUT 300 SKIP_RETURN_CODE 77)

# The manifests' database roles: the StatefulSet's init script, --migrate as the owner, a server
# as reacq_serving (DML only).
add_test(NAME reacq_pg_roles_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/pg_roles_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(reacq_pg_roles_test PROPERTIES LABELS pg TIMEOUT 300 SKIP_RETURN_CODE 77)
