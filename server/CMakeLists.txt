# server/: reacq-server. The SQLite store (server/store/), the proto <-> core conversion and
# validation, the one status mapping, the gRPC service with its stream reactors, the
# configuration, and the program.
find_package(gRPC CONFIG REQUIRED)
find_package(SQLite3 REQUIRED)
# OpenSSL: to check at start that the TLS key belongs to its certificate (gRPC uses it anyway).
find_package(OpenSSL REQUIRED)

reacq_library(reacq_sqlite_store SOURCES store/sqlite_object_store.cc
  DEPS reacq_store reacq_model PRIVATE_DEPS SQLite::SQLite3 spdlog::spdlog)

# PostgreSQL (a fleet of servers on one database): libpqxx 6 (Debian 12 libpqxx-dev).
find_package(PkgConfig REQUIRED)
pkg_check_modules(PQXX REQUIRED IMPORTED_TARGET libpqxx)
reacq_library(reacq_pg_store SOURCES store/postgres_object_store.cc
  DEPS reacq_store reacq_model PRIVATE_DEPS PkgConfig::PQXX spdlog::spdlog)

reacq_library(reacq_server
  SOURCES auth.cc status_mapping.cc convert.cc config.cc frame_cache.cc worker_pool.cc service.cc
          service_state.cc watch_hub.cc watch_reactor.cc detect_reactor.cc frame_processing.cc
          unary_handlers.cc
          server.cc store_sync.cc metrics.cc server_metrics.cc metrics_http.cc
  DEPS reacq_engine reacq_sqlite_store reacq_pg_store reacq_proto gRPC::grpc++ Threads::Threads
  PRIVATE_DEPS gRPC::grpc++_reflection OpenSSL::Crypto spdlog::spdlog opencv_imgproc opencv_imgcodecs
               reacq_flags)
target_compile_definitions(reacq_server PRIVATE REACQ_VERSION="${PROJECT_VERSION}")
# The reflection plugin registers itself from a static initialiser: keep the library linked.
target_link_options(reacq_server INTERFACE "LINKER:--no-as-needed")

reacq_program(reacq-server SOURCES main.cc DEPS reacq_server spdlog::spdlog)
