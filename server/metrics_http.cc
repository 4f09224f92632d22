#include "server/metrics_http.h"

#include <httplib.h>
#include <sys/socket.h>

#include <thread>

namespace reacq::server {

Status ParseMetricsListen(const std::string& text, std::string* host, int* port) {
  std::string h = "127.0.0.1";
  std::string p = text;
  const size_t colon = text.rfind(':');
  if (colon != std::string::npos) {
    h = text.substr(0, colon);
    p = text.substr(colon + 1);
    if (h.empty()) h = "127.0.0.1";
    if (h.size() >= 2 && h.front() == '[' && h.back() == ']') h = h.substr(1, h.size() - 2);
  }
  const auto bad = [&] {
    return InvalidArgument(
        "metrics listen address must be HOST:PORT (or :PORT, PORT) with a "
        "port in 0..65535, got '" +
        text + "'");
  };
  if (p.empty() || p.size() > 5 || h.empty()) return bad();
  int value = 0;
  for (const char c : p) {
    if (c < '0' || c > '9') return bad();
    value = value * 10 + (c - '0');
  }
  if (value > 65535) return bad();
  *host = h;
  *port = value;
  return Status::Ok();
}

struct MetricsHttpServer::Impl {
  httplib::Server http;
  std::thread thread;
  std::string host;
  int port = 0;
};

MetricsHttpServer::MetricsHttpServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

MetricsHttpServer::~MetricsHttpServer() {
  impl_->http.stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

StatusOr<std::unique_ptr<MetricsHttpServer>> MetricsHttpServer::Start(
    const std::string& listen, std::function<std::string()> render) {
  auto impl = std::make_unique<Impl>();
  int port = 0;
  REACQ_RETURN_IF_ERROR(ParseMetricsListen(listen, &impl->host, &port));
  impl->http.Get("/metrics", [render](const httplib::Request&, httplib::Response& res) {
    res.set_content(render(), "text/plain; version=0.0.4; charset=utf-8");
  });
  impl->http.Get("/", [](const httplib::Request&, httplib::Response& res) {
    res.set_content("reacq-server metrics: /metrics\n", "text/plain; charset=utf-8");
  });
  // SO_REUSEADDR only (httplib's default adds SO_REUSEPORT, which would let two processes
  // share the port silently).
  impl->http.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, reinterpret_cast<const void*>(&yes), sizeof(yes));
  });
  if (port == 0) {
    impl->port = impl->http.bind_to_any_port(impl->host);
    if (impl->port <= 0) return Unavailable("metrics: cannot listen on " + listen);
  } else {
    if (!impl->http.bind_to_port(impl->host, port)) {
      return Unavailable("metrics: cannot listen on " + listen + " (in use?)");
    }
    impl->port = port;
  }
  Impl* raw = impl.get();
  impl->thread = std::thread([raw] { raw->http.listen_after_bind(); });
  return std::unique_ptr<MetricsHttpServer>(new MetricsHttpServer(std::move(impl)));
}

int MetricsHttpServer::port() const { return impl_->port; }

std::string MetricsHttpServer::url() const {
  const bool v6 = impl_->host.find(':') != std::string::npos;
  return "http://" + (v6 ? "[" + impl_->host + "]" : impl_->host) + ":" +
         std::to_string(impl_->port) + "/metrics";
}

}  // namespace reacq::server
