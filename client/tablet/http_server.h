// A small bounded HTTP/1.1 server (HTTPS optional) on Boost.Beast and Asio, for reacq-tablet: the
// one part of Reacq that a site's Wi-Fi reaches (issue 32). Every resource a client can make it
// hold is bounded:
//   - header bytes (max_header_bytes; more: 431) and header fields (max_header_count; more: 431);
//   - body bytes, chunked bodies included (max_body_bytes; more: 413, the rest is not read);
//   - connections (max_connections): at the limit, a new connection closes the one that has waited
//     longest for its request to arrive (idle or slow); when none is waiting, the new one is
//     closed;
//   - time: the TLS handshake plus each request (header and body) must arrive within
//     request_timeout_s of the connection's being ready for it, so a client that trickles bytes
//     (slowloris) or holds a socket idle is cut off (a request half-read gets 408).
// Handlers are asynchronous: a handler gets the request and a Reply it calls once, later and from
// any thread (e.g. a gRPC callback); no slow client or slow call holds a thread. All sockets are
// served by one thread.
//
// TLS: 1.2 or later only; the certificate and key files are checked for changes every
// tls_reload_interval_s and reloaded for new connections (a bad pair is logged and the old one
// stays), as reacq-server does with its TLS files.
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <cstddef>
#include <functional>
#include <memory>
#include <string>

namespace reacq::tablet {

namespace http = boost::beast::http;

struct HttpRequest {
  http::request<http::string_body> message;
  std::string remote_address;  // the client's IP address, without port
};
using HttpResponse = http::response<http::string_body>;
// Sends the response; call it exactly once, from any thread.
using HttpReply = std::function<void(HttpResponse)>;
using HttpHandler = std::function<void(std::shared_ptr<const HttpRequest>, HttpReply)>;

struct HttpServerOptions {
  std::string host = "127.0.0.1";   // the address to listen on
  int port = 0;                     // 0: any free port (port() tells which)
  size_t max_header_bytes = 16384;  // request line + header fields, bytes
  size_t max_header_count = 64;     // header fields
  size_t max_body_bytes = 1 << 20;  // decoded body (Content-Length or chunked), bytes
  size_t max_connections = 128;     // open connections, idle ones included
  double request_timeout_s = 10;    // handshake / each request must arrive within this
  std::string https_cert;           // PEM chain; "" = plain HTTP
  std::string https_key;            // PEM key of https_cert
  int tls_reload_interval_s = 60;   // how often the TLS files are checked for changes
  // Called (on the server's thread) when a request's header has arrived and a body follows:
  // that body's limit in bytes (max_body_bytes still caps it), or 0 to answer `*refusal`
  // without reading the body. Unset: max_body_bytes for every request.
  std::function<size_t(const http::request_header<>& header, HttpResponse* refusal)> body_policy;
};

class HttpServer {
 public:
  HttpServer();
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // Binds and listens (no request is served before Run). "" or the error, in words.
  std::string Listen(const HttpServerOptions& options, HttpHandler handler);
  int port() const;
  // The context the server runs on (timers of handlers; handlers are called on its thread).
  boost::asio::io_context& io_context();
  // Serves until Stop; returns on the calling thread.
  void Run();
  // Safe from any thread. SIGINT and SIGTERM stop it too (an Asio signal set on its thread).
  void Stop();

  struct Impl;  // http_server.cc

 private:
  std::shared_ptr<Impl> impl_;
};

}  // namespace reacq::tablet
