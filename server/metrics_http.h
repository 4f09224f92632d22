// --metrics-listen: serves GET /metrics (Prometheus text exposition 0.0.4) over HTTP/1.1 with a
// small bounded responder of its own (server/metrics_http.cc says why not cpp-httplib), on its
// own threads. Plaintext and without authentication: the metrics hold counts, timings and
// camera ids, never images or tokens.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "core/common/status.h"

namespace reacq::server {

// "HOST:PORT", "[::1]:PORT", ":PORT" or "PORT" (the last two on 127.0.0.1) -> host and port
// (0..65535; 0 = any free port). INVALID_ARGUMENT otherwise.
Status ParseMetricsListen(const std::string& text, std::string* host, int* port);

class MetricsHttpServer {
 public:
  // Listens on `listen` (ParseMetricsListen) and serves `render()` at /metrics.
  // UNAVAILABLE when the address cannot be bound.
  static StatusOr<std::unique_ptr<MetricsHttpServer>> Start(const std::string& listen,
                                                            std::function<std::string()> render);
  ~MetricsHttpServer();  // stops serving
  MetricsHttpServer(const MetricsHttpServer&) = delete;
  MetricsHttpServer& operator=(const MetricsHttpServer&) = delete;

  int port() const;
  std::string url() const;  // http://HOST:PORT/metrics

 private:
  struct Impl;
  explicit MetricsHttpServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace reacq::server
