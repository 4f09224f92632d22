// The bounded HTTP server of http_server.h. One io_context run by one thread: every connection's
// state (and the registry used to choose which connection to close at the limit) is touched on
// that thread only; replies from other threads are posted to it.
#include "client/tablet/http_server.h"

#include <openssl/ssl.h>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http/read.hpp>
#include <boost/beast/http/write.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>
#include <chrono>
#include <csignal>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <optional>
#include <sstream>
#include <vector>

namespace reacq::tablet {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace ssl = asio::ssl;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;

// The tablet's error form ({"error": {"code", "message", "hint"}}) for the refusals made before a
// handler sees the request; the messages are fixed ASCII with no characters to escape.
HttpResponse ErrorResponse(http::status status, const char* code, const std::string& message) {
  HttpResponse res{status, 11};
  res.set(http::field::content_type, "application/json");
  res.set(http::field::cache_control, "no-store");
  res.body() = std::string("{\"error\":{\"code\":\"") + code + "\",\"message\":\"" + message +
               "\",\"hint\":\"\"}}";
  res.keep_alive(false);
  return res;
}

std::optional<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

// A TLS 1.2+ server context from PEM text, or the error.
std::shared_ptr<ssl::context> MakeTlsContext(const std::string& cert_pem,
                                             const std::string& key_pem, std::string* error) {
  try {
    auto ctx = std::make_shared<ssl::context>(ssl::context::tls_server);
    ctx->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 |
                     ssl::context::no_sslv3 | ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1 |
                     ssl::context::single_dh_use);
    if (SSL_CTX_set_min_proto_version(ctx->native_handle(), TLS1_2_VERSION) != 1) {
      *error = "cannot set the TLS floor to 1.2";
      return nullptr;
    }
    ctx->use_certificate_chain(asio::buffer(cert_pem));
    ctx->use_private_key(asio::buffer(key_pem), ssl::context::pem);
    if (SSL_CTX_check_private_key(ctx->native_handle()) != 1) {
      *error = "the key does not match the certificate";
      return nullptr;
    }
    return ctx;
  } catch (const boost::system::system_error& e) {
    *error = e.what();
    return nullptr;
  }
}

// What the registry needs of a connection, whatever its stream.
struct ConnectionBase {
  virtual ~ConnectionBase() = default;
  virtual void Evict() = 0;
  bool waiting = false;  // waiting for (the rest of) a request: may be closed at the limit
  bool closed = false;
  Clock::time_point waiting_since;
};

}  // namespace

struct HttpServer::Impl : std::enable_shared_from_this<HttpServer::Impl> {
  asio::io_context ioc{1};
  tcp::acceptor acceptor{ioc};
  asio::signal_set signals{ioc, SIGINT, SIGTERM};
  asio::steady_timer reload_timer{ioc};
  HttpServerOptions options;
  HttpHandler handler;
  std::shared_ptr<ssl::context> tls;  // the current context; new connections take it
  std::string cert_pem, key_pem;      // the files' contents tried last
  std::map<uint64_t, std::weak_ptr<ConnectionBase>> connections;
  uint64_t next_id = 0;

  Clock::duration timeout() const {
    return std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(options.request_timeout_s));
  }

  void Accept();
  // Room for one more connection: closes the one waiting longest when at the limit. False when
  // every connection is busy in a handler.
  bool MakeRoom();
  void ScheduleReload();
  void Reload();
};

namespace {

template <class Stream>
class Connection : public ConnectionBase, public std::enable_shared_from_this<Connection<Stream>> {
 public:
  template <class... Args>
  Connection(std::shared_ptr<HttpServer::Impl> server, std::string remote,
             std::shared_ptr<ssl::context> tls, Args&&... args)
      : tls_(std::move(tls)),
        stream_(std::forward<Args>(args)...),
        buffer_(server->options.max_header_bytes + 65536),
        server_(std::move(server)),
        remote_(std::move(remote)) {}

  void Start() {
    if constexpr (std::is_same_v<Stream, beast::tcp_stream>) {
      ReadRequest();
    } else {
      Wait();
      beast::get_lowest_layer(stream_).expires_after(server_->timeout());
      stream_.async_handshake(ssl::stream_base::server,
                              [self = this->shared_from_this()](beast::error_code ec) {
                                self->waiting = false;
                                if (ec) return self->Close();
                                self->ReadRequest();
                              });
    }
  }

  void Evict() override {
    closed = true;
    waiting = false;
    beast::error_code ignored;
    beast::get_lowest_layer(stream_).socket().close(ignored);
  }

 private:
  void Wait() {
    waiting = true;
    waiting_since = Clock::now();
  }

  void ReadRequest() {
    if (closed) return;
    parser_.emplace();
    parser_->header_limit(static_cast<std::uint32_t>(server_->options.max_header_bytes));
    parser_->body_limit(server_->options.max_body_bytes);
    body_limit_ = server_->options.max_body_bytes;
    Wait();
    beast::get_lowest_layer(stream_).expires_after(server_->timeout());
    http::async_read_header(
        stream_, buffer_, *parser_,
        [self = this->shared_from_this()](beast::error_code ec, size_t) { self->OnHeader(ec); });
  }

  // The header is in: its fields counted, then the body (if any) read under the limit that
  // body_policy gives this request, within the same request timeout.
  void OnHeader(beast::error_code ec) {
    if (ec || closed) return OnRead(ec);
    const auto& header = parser_->get();
    const auto fields = static_cast<size_t>(std::distance(header.begin(), header.end()));
    if (fields > server_->options.max_header_count) {
      waiting = false;
      return Refuse(http::status::request_header_fields_too_large, "RESOURCE_EXHAUSTED",
                    "the request has more than " +
                        std::to_string(server_->options.max_header_count) + " header fields",
                    /*drain=*/true);
    }
    if (parser_->is_done()) return OnRead(ec);
    size_t limit = server_->options.max_body_bytes;
    if (server_->options.body_policy) {
      HttpResponse refusal;
      limit = std::min(limit, server_->options.body_policy(header, &refusal));
      if (limit == 0) {
        waiting = false;
        keep_alive_ = false;
        drain_ = true;
        return Write(std::move(refusal));
      }
    }
    // The parser checked Content-Length against the limit it had when the header ended.
    const auto length = parser_->content_length();
    if (length && *length > limit) {
      waiting = false;
      return Refuse(http::status::payload_too_large, "RESOURCE_EXHAUSTED",
                    "the request body is larger than " + std::to_string(limit) + " bytes",
                    /*drain=*/true);
    }
    parser_->body_limit(limit);
    body_limit_ = limit;
    http::async_read(
        stream_, buffer_, *parser_,
        [self = this->shared_from_this()](beast::error_code ec2, size_t) { self->OnRead(ec2); });
  }

  void OnRead(beast::error_code ec) {
    waiting = false;
    if (closed || ec == asio::error::operation_aborted) return;
    if (ec == http::error::end_of_stream || ec == asio::error::eof ||
        ec == asio::error::connection_reset) {
      return Close();
    }
    if (ec == beast::error::timeout) {
      // A request begun and not finished in time gets 408; an idle connection just closes.
      if (!parser_->got_some()) return Close();
      return Refuse(http::status::request_timeout, "DEADLINE_EXCEEDED",
                    "the request did not arrive within the request timeout");
    }
    if (ec == http::error::header_limit || ec == http::error::buffer_overflow) {
      return Refuse(http::status::request_header_fields_too_large, "RESOURCE_EXHAUSTED",
                    "the request header is larger than " +
                        std::to_string(server_->options.max_header_bytes) + " bytes");
    }
    if (ec == http::error::body_limit) {
      return Refuse(http::status::payload_too_large, "RESOURCE_EXHAUSTED",
                    "the request body is larger than " + std::to_string(body_limit_) + " bytes",
                    /*drain=*/true);
    }
    if (ec.category() == http::make_error_code(http::error::end_of_stream).category()) {
      return Refuse(http::status::bad_request, "INVALID_ARGUMENT", "malformed HTTP request");
    }
    if (ec) return Close();  // a socket or TLS error: nothing to answer to

    auto request = std::make_shared<HttpRequest>();
    request->message = parser_->release();
    request->remote_address = remote_;
    keep_alive_ = request->message.keep_alive();
    // The handler's time is the handler's (its own deadlines); the socket waits for the reply.
    beast::get_lowest_layer(stream_).expires_never();
    auto self = this->shared_from_this();
    HttpReply reply = [self](HttpResponse res) {
      auto executor = self->stream_.get_executor();
      asio::post(executor, [self, res = std::move(res)]() mutable { self->Write(std::move(res)); });
    };
    try {
      server_->handler(std::move(request), std::move(reply));
    } catch (const std::exception& e) {
      Write(ErrorResponse(http::status::internal_server_error, "INTERNAL",
                          "reacq-tablet: unexpected error"));
      std::cerr << "reacq-tablet: a handler threw: " << e.what() << "\n";
    }
  }

  // Answers and closes. With `drain`, for a body over the limit that the client (a browser) may
  // still be sending, the rest is read and discarded, up to kDrainBytes or kDrainTime, so that
  // closing with unread data does not reset the connection before the client has read the
  // answer. A draining connection is the first to be closed at the connection limit.
  void Refuse(http::status status, const char* code, const std::string& message,
              bool drain = false) {
    keep_alive_ = false;
    drain_ = drain;
    Write(ErrorResponse(status, code, message));
  }

  static constexpr size_t kDrainBytes = 32 << 20;
  static constexpr std::chrono::seconds kDrainTime{5};

  void Drain() {
    auto& tcp_stream = beast::get_lowest_layer(stream_);
    beast::error_code ignored;
    tcp_stream.socket().shutdown(tcp::socket::shutdown_send, ignored);
    if (drain_buffer_.empty()) {
      drain_buffer_.resize(65536);
      tcp_stream.expires_after(kDrainTime);
      waiting = true;
      waiting_since = Clock::time_point::min();
    }
    tcp_stream.async_read_some(asio::buffer(drain_buffer_),
                               [self = this->shared_from_this()](beast::error_code ec, size_t n) {
                                 self->drained_ += n;
                                 if (ec || self->drained_ >= kDrainBytes || self->closed) {
                                   self->closed = true;
                                   beast::error_code ignored2;
                                   beast::get_lowest_layer(self->stream_).socket().close(ignored2);
                                   return;
                                 }
                                 self->Drain();
                               });
  }

  void Write(HttpResponse res) {
    if (closed) return;
    res.keep_alive(keep_alive_ && res.keep_alive());
    res.prepare_payload();
    response_.emplace(std::move(res));
    beast::get_lowest_layer(stream_).expires_after(server_->timeout());
    http::async_write(stream_, *response_,
                      [self = this->shared_from_this()](beast::error_code ec, size_t) {
                        const bool again = !ec && self->response_->keep_alive();
                        self->response_.reset();
                        if (again) return self->ReadRequest();
                        if (self->drain_ && !ec) return self->Drain();
                        self->Close();
                      });
  }

  void Close() {
    if (closed) return;
    closed = true;
    beast::error_code ignored;
    if constexpr (std::is_same_v<Stream, beast::tcp_stream>) {
      stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
      stream_.socket().close(ignored);
    } else {
      beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(2));
      stream_.async_shutdown([self = this->shared_from_this()](beast::error_code) {
        beast::error_code ignored2;
        beast::get_lowest_layer(self->stream_).socket().close(ignored2);
      });
    }
  }

  std::shared_ptr<ssl::context> tls_;  // the context of this connection, if TLS
  Stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::optional<HttpResponse> response_;
  bool keep_alive_ = false;
  size_t body_limit_ = 0;  // of the request being read
  bool drain_ = false;     // after the answer, read and discard what the client still sends
  std::vector<char> drain_buffer_;
  size_t drained_ = 0;
  std::shared_ptr<HttpServer::Impl> server_;
  std::string remote_;
};

}  // namespace

bool HttpServer::Impl::MakeRoom() {
  size_t live = 0;
  std::shared_ptr<ConnectionBase> oldest;
  for (auto it = connections.begin(); it != connections.end();) {
    auto c = it->second.lock();
    if (!c || c->closed) {
      it = connections.erase(it);
      continue;
    }
    ++live;
    if (c->waiting && (!oldest || c->waiting_since < oldest->waiting_since)) oldest = c;
    ++it;
  }
  if (live < options.max_connections) return true;
  if (!oldest) return false;
  oldest->Evict();
  return true;
}

void HttpServer::Impl::Accept() {
  acceptor.async_accept(ioc, [self = shared_from_this()](beast::error_code ec, tcp::socket socket) {
    if (ec == asio::error::operation_aborted || !self->acceptor.is_open()) return;
    if (!ec) {
      if (!self->MakeRoom()) {
        beast::error_code ignored;
        socket.close(ignored);
      } else {
        beast::error_code addr_ec;
        const auto endpoint = socket.remote_endpoint(addr_ec);
        std::string remote = addr_ec ? "" : endpoint.address().to_string();
        std::shared_ptr<ConnectionBase> base;
        if (self->tls) {
          auto c = std::make_shared<Connection<beast::ssl_stream<beast::tcp_stream>>>(
              self, std::move(remote), self->tls, std::move(socket), *self->tls);
          c->Start();
          base = c;
        } else {
          auto c = std::make_shared<Connection<beast::tcp_stream>>(self, std::move(remote), nullptr,
                                                                   std::move(socket));
          c->Start();
          base = c;
        }
        self->connections[self->next_id++] = base;
      }
    }
    // EMFILE and the like: accept again shortly rather than spin.
    if (ec) {
      auto timer = std::make_shared<asio::steady_timer>(self->ioc, std::chrono::milliseconds(100));
      timer->async_wait([self, timer](beast::error_code) { self->Accept(); });
      return;
    }
    self->Accept();
  });
}

void HttpServer::Impl::ScheduleReload() {
  reload_timer.expires_after(std::chrono::seconds(options.tls_reload_interval_s));
  reload_timer.async_wait([self = shared_from_this()](beast::error_code ec) {
    if (ec) return;
    self->Reload();
    self->ScheduleReload();
  });
}

void HttpServer::Impl::Reload() {
  const auto cert = ReadFile(options.https_cert);
  const auto key = ReadFile(options.https_key);
  if (!cert || !key) {
    std::cerr << "reacq-tablet: TLS: cannot read " << options.https_cert << " or "
              << options.https_key << "; the current certificate stays\n";
    return;
  }
  if (*cert == cert_pem && *key == key_pem) return;
  cert_pem = *cert;
  key_pem = *key;
  std::string error;
  auto ctx = MakeTlsContext(cert_pem, key_pem, &error);
  if (!ctx) {
    std::cerr << "reacq-tablet: TLS: the changed " << options.https_cert << " / "
              << options.https_key << " are not loaded (" << error
              << "); the current certificate stays\n";
    return;
  }
  tls = std::move(ctx);
  std::cerr << "reacq-tablet: TLS: reloaded " << options.https_cert << "\n";
}

HttpServer::HttpServer() : impl_(std::make_shared<Impl>()) {}
HttpServer::~HttpServer() { Stop(); }

std::string HttpServer::Listen(const HttpServerOptions& options, HttpHandler handler) {
  Impl& s = *impl_;
  s.options = options;
  s.handler = std::move(handler);
  if (!options.https_cert.empty()) {
    const auto cert = ReadFile(options.https_cert);
    const auto key = ReadFile(options.https_key);
    if (!cert || !key) {
      return "cannot read " + options.https_cert + " or " + options.https_key;
    }
    s.cert_pem = *cert;
    s.key_pem = *key;
    std::string error;
    s.tls = MakeTlsContext(s.cert_pem, s.key_pem, &error);
    if (!s.tls) {
      return "cannot serve HTTPS with " + options.https_cert + " and " + options.https_key + " (" +
             error + ")";
    }
  }
  beast::error_code ec;
  tcp::endpoint endpoint;
  const auto address =
      asio::ip::make_address(options.host == "localhost" ? "127.0.0.1" : options.host, ec);
  if (!ec) {
    endpoint = tcp::endpoint(address, static_cast<unsigned short>(options.port));
  } else {  // a host name: its first address
    tcp::resolver resolver(s.ioc);
    const auto found = resolver.resolve(options.host, std::to_string(options.port), ec);
    if (ec || found.empty()) {
      return "cannot listen on " + options.host + ": " +
             (ec ? ec.message() : std::string("no address"));
    }
    endpoint = found.begin()->endpoint();
  }
  s.acceptor.open(endpoint.protocol(), ec);
  if (!ec) s.acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) s.acceptor.bind(endpoint, ec);
  if (!ec) s.acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    return "cannot listen on " + options.host + ":" + std::to_string(options.port) + " (" +
           ec.message() + (options.port != 0 ? "; in use? try another --listen port)" : ")");
  }
  return "";
}

int HttpServer::port() const { return impl_->acceptor.local_endpoint().port(); }
boost::asio::io_context& HttpServer::io_context() { return impl_->ioc; }

void HttpServer::Run() {
  Impl& s = *impl_;
  s.signals.async_wait([&s](beast::error_code ec, int) {
    if (!ec) s.ioc.stop();
  });
  if (s.tls) s.ScheduleReload();
  s.Accept();
  s.ioc.run();
}

void HttpServer::Stop() { impl_->ioc.stop(); }

}  // namespace reacq::tablet
