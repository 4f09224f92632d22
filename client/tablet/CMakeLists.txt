# client/tablet: reacq-tablet, the web gateway serving the tablet page (index.html, app.js and
# app.css, embedded in the binary) and talking gRPC to the server.
if(NOT TARGET reacq_proto)
  return()
endif()
find_package(nlohmann_json 3 REQUIRED)
# HTTP(S) on Boost.Beast and Asio SSL (Debian 12's libboost-dev 1.74: header-only; issue 32 says
# why not cpp-httplib any more); OpenSSL for TLS and RAND_bytes (session ids, CSRF tokens).
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED)

# Embed the page: re-configured whenever one of its files changes.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/index.html
  ${CMAKE_CURRENT_SOURCE_DIR}/app.js ${CMAKE_CURRENT_SOURCE_DIR}/app.css)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/index.html REACQ_TABLET_PAGE)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/app.js REACQ_TABLET_JS)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/app.css REACQ_TABLET_CSS)
configure_file(page.h.in ${PROJECT_BINARY_DIR}/client/tablet/page.h @ONLY)

reacq_program(reacq-tablet SOURCES tablet_main.cc http_server.cc
  DEPS reacq_proto reacq_client_common Boost::headers OpenSSL::SSL OpenSSL::Crypto
       nlohmann_json::nlohmann_json Threads::Threads)
