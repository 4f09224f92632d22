# client/tablet: reacq-tablet, the web gateway serving the tablet page (index.html, embedded in
# the binary) and talking gRPC to the server.
if(NOT TARGET reacq_proto)
  return()
endif()
find_package(nlohmann_json 3 REQUIRED)
# Debian's libcpp-httplib-dev is the compiled flavour of the header (a shared library).
find_package(PkgConfig REQUIRED)
# It is built with CPPHTTPLIB_OPENSSL_SUPPORT (its pkg-config Cflags define it, and the library
# links libssl): httplib::SSLServer serves HTTPS.
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(OpenSSL REQUIRED)  # RAND_bytes for session ids and CSRF tokens

# Embed the page: re-configured whenever index.html changes.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/index.html)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/index.html REACQ_TABLET_PAGE)
configure_file(page.h.in ${PROJECT_BINARY_DIR}/client/tablet/page.h @ONLY)

reacq_program(reacq-tablet SOURCES tablet_main.cc
  DEPS reacq_proto reacq_client_common PkgConfig::CPP_HTTPLIB OpenSSL::Crypto nlohmann_json::nlohmann_json Threads::Threads)
