#include "server/metrics_http.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <algorithm>
#include <cstring>
#include <deque>
#include <mutex>
#include <thread>
#include <vector>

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

namespace {

using Clock = std::chrono::steady_clock;

// What one connection may cost: its request head (request line + headers) must arrive whole
// within kHeadBytes and kHeadTimeout; the answer must be taken within kWriteTimeout. Heads are
// read by one poll loop for up to kPending connections at once, so that clients who stall
// (slowloris) hold no thread; kWorkers threads render and write the answers, kQueued heads wait
// for them. Connections over those bounds are closed on accept.
constexpr size_t kHeadBytes = 8192;
constexpr auto kHeadTimeout = std::chrono::seconds(5);
constexpr auto kWriteTimeout = std::chrono::seconds(5);
constexpr size_t kPending = 64;
constexpr int kWorkers = 2;
constexpr size_t kQueued = 16;

int MsLeft(Clock::time_point deadline) {
  const auto left =
      std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
  return left <= 0 ? 0 : static_cast<int>(left);
}

bool HeadComplete(const std::string& head) {
  return head.find("\r\n\r\n") != std::string::npos || head.find("\n\n") != std::string::npos;
}

void WriteAll(int fd, const std::string& data) {
  const Clock::time_point deadline = Clock::now() + kWriteTimeout;
  size_t sent = 0;
  while (sent < data.size()) {
    pollfd p{fd, POLLOUT, 0};
    if (poll(&p, 1, MsLeft(deadline)) <= 0) return;
    const ssize_t n = send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) {
      if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
      return;
    }
    sent += static_cast<size_t>(n);
  }
}

std::string Response(int code, const char* reason, const std::string& type,
                     const std::string& body, bool head_only) {
  std::string out = "HTTP/1.1 " + std::to_string(code) + " " + reason +
                    "\r\nContent-Type: " + type +
                    "\r\nContent-Length: " + std::to_string(body.size()) +
                    "\r\nConnection: close\r\n";
  if (code == 405) out += "Allow: GET, HEAD\r\n";
  out += "\r\n";
  if (!head_only) out += body;
  return out;
}

void Close(int fd) {
  shutdown(fd, SHUT_RDWR);
  close(fd);
}

}  // namespace

// A deliberately small HTTP/1.1 responder for one GET endpoint, not a general server: every
// connection carries one request and is closed after the answer. It replaced cpp-httplib here
// because Debian 12's cpp-httplib (0.11.4) bounds each header line but not their number: one
// client sending header lines without end grew the server without bound (64 MB of them: RSS
// 91 -> 212 MB); see tests/server/metrics_hostile_test.py.
struct MetricsHttpServer::Impl {
  struct Pending {
    int fd;
    std::string head;
    Clock::time_point deadline;
  };
  struct Job {
    int fd;
    std::string head;  // empty: the head was over kHeadBytes (431)
  };

  std::function<std::string()> render;
  std::string host;
  int port = 0;
  int listen_fd = -1;
  int wake[2] = {-1, -1};  // a pipe: written to stop the poll loop
  std::atomic<bool> stopping{false};
  std::mutex mutex;
  std::condition_variable cv;
  std::deque<Job> queue;  // complete heads waiting for a worker
  std::thread poller;
  std::vector<std::thread> workers;

  ~Impl() {
    for (const Job& job : queue) close(job.fd);
    if (listen_fd >= 0) close(listen_fd);
    for (const int fd : wake) {
      if (fd >= 0) close(fd);
    }
  }

  void Answer(const Job& job) {
    if (job.head.empty()) {
      WriteAll(job.fd, Response(431, "Request Header Fields Too Large", "text/plain",
                                "request head over 8192 bytes\n", false));
      return;
    }
    const std::string line = job.head.substr(0, job.head.find_first_of("\r\n"));
    const size_t sp1 = line.find(' ');
    const size_t sp2 = sp1 == std::string::npos ? std::string::npos : line.find(' ', sp1 + 1);
    if (sp2 == std::string::npos || line.find(' ', sp2 + 1) != std::string::npos) {
      WriteAll(job.fd,
               Response(400, "Bad Request", "text/plain", "malformed request line\n", false));
      return;
    }
    const std::string method = line.substr(0, sp1);
    std::string target = line.substr(sp1 + 1, sp2 - sp1 - 1);
    const std::string version = line.substr(sp2 + 1);
    if (version != "HTTP/1.1" && version != "HTTP/1.0") {
      WriteAll(job.fd, Response(400, "Bad Request", "text/plain", "not HTTP/1.x\n", false));
      return;
    }
    const bool head_only = method == "HEAD";
    if (method != "GET" && !head_only) {
      // Any body is never read: the connection is closed after this answer.
      WriteAll(job.fd,
               Response(405, "Method Not Allowed", "text/plain", "GET or HEAD only\n", false));
      return;
    }
    target = target.substr(0, target.find('?'));
    if (target == "/metrics") {
      WriteAll(job.fd, Response(200, "OK", "text/plain; version=0.0.4; charset=utf-8", render(),
                                head_only));
    } else if (target == "/") {
      WriteAll(job.fd, Response(200, "OK", "text/plain; charset=utf-8",
                                "reacq-server metrics: /metrics\n", head_only));
    } else {
      WriteAll(job.fd,
               Response(404, "Not Found", "text/plain", "not found; try /metrics\n", head_only));
    }
  }

  void WorkerLoop() {
    for (;;) {
      Job job;
      {
        std::unique_lock<std::mutex> lock(mutex);
        cv.wait(lock, [&] { return stopping.load() || !queue.empty(); });
        if (stopping.load()) return;
        job = std::move(queue.front());
        queue.pop_front();
      }
      Answer(job);
      Close(job.fd);
    }
  }

  // Hands a connection to the workers; closes it when kQueued already wait.
  void Dispatch(int fd, std::string head) {
    std::lock_guard<std::mutex> lock(mutex);
    if (queue.size() >= kQueued) {
      Close(fd);
      return;
    }
    queue.push_back(Job{fd, std::move(head)});
    cv.notify_one();
  }

  void PollLoop() {
    std::vector<Pending> pending;
    std::vector<pollfd> fds;
    char buf[4096];
    while (!stopping.load()) {
      fds.assign({{listen_fd, POLLIN, 0}, {wake[0], POLLIN, 0}});
      Clock::time_point next = Clock::now() + std::chrono::hours(1);
      for (const Pending& p : pending) {
        fds.push_back({p.fd, POLLIN, 0});
        next = std::min(next, p.deadline);
      }
      if (poll(fds.data(), fds.size(), MsLeft(next)) < 0 && errno != EINTR) return;
      if (stopping.load() || (fds[1].revents & POLLIN) != 0) break;
      const Clock::time_point now = Clock::now();
      std::vector<Pending> still;
      for (size_t i = 0; i < pending.size(); ++i) {
        Pending& p = pending[i];
        const short events = fds[i + 2].revents;
        if (events != 0) {
          const size_t want = std::min(sizeof(buf), kHeadBytes + 1 - p.head.size());
          const ssize_t n = recv(p.fd, buf, want, MSG_DONTWAIT);
          if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {
            Close(p.fd);  // the client left
            continue;
          }
          if (n > 0) p.head.append(buf, static_cast<size_t>(n));
          if (HeadComplete(p.head) && p.head.size() <= kHeadBytes) {
            Dispatch(p.fd, std::move(p.head));
            continue;
          }
          if (p.head.size() > kHeadBytes) {
            Dispatch(p.fd, "");  // 431
            continue;
          }
        }
        if (now >= p.deadline) {
          Close(p.fd);  // too slow: the head did not arrive in time
          continue;
        }
        still.push_back(std::move(p));
      }
      pending = std::move(still);
      if ((fds[0].revents & POLLIN) != 0) {
        const int fd = accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
        if (fd >= 0) {
          if (pending.size() >= kPending) {
            Close(fd);  // over the bound: refused, never queued without end
          } else {
            pending.push_back(Pending{fd, std::string(), now + kHeadTimeout});
          }
        }
      }
    }
    for (const Pending& p : pending) Close(p.fd);
  }
};

MetricsHttpServer::MetricsHttpServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

MetricsHttpServer::~MetricsHttpServer() {
  impl_->stopping = true;
  const char c = 1;
  (void)!write(impl_->wake[1], &c, 1);
  if (impl_->poller.joinable()) impl_->poller.join();
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);  // no lost wake-up for a worker
  }
  impl_->cv.notify_all();
  for (std::thread& t : impl_->workers) t.join();
}  // ~Impl closes the sockets

StatusOr<std::unique_ptr<MetricsHttpServer>> MetricsHttpServer::Start(
    const std::string& listen, std::function<std::string()> render) {
  auto impl = std::make_unique<Impl>();
  impl->render = std::move(render);
  int port = 0;
  REACQ_RETURN_IF_ERROR(ParseMetricsListen(listen, &impl->host, &port));

  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (getaddrinfo(impl->host.c_str(), service.c_str(), &hints, &found) != 0 || found == nullptr) {
    return Unavailable("metrics: cannot resolve " + impl->host + " (" + listen + ")");
  }
  int fd = -1;
  for (addrinfo* a = found; a != nullptr && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) continue;
    // SO_REUSEADDR only (no SO_REUSEPORT, which would let two processes share the port).
    const int yes = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
    if (bind(fd, a->ai_addr, a->ai_addrlen) != 0 || ::listen(fd, 16) != 0) {
      close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(found);
  if (fd < 0) return Unavailable("metrics: cannot listen on " + listen + " (in use?)");
  impl->listen_fd = fd;
  sockaddr_storage bound{};
  socklen_t len = sizeof(bound);
  getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len);
  impl->port = ntohs(bound.ss_family == AF_INET6
                         ? reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port
                         : reinterpret_cast<sockaddr_in*>(&bound)->sin_port);
  if (pipe2(impl->wake, O_CLOEXEC) != 0) {
    return Unavailable(std::string("metrics: pipe: ") + std::strerror(errno));
  }
  Impl* raw = impl.get();
  impl->poller = std::thread([raw] { raw->PollLoop(); });
  for (int i = 0; i < kWorkers; ++i) impl->workers.emplace_back([raw] { raw->WorkerLoop(); });
  return std::unique_ptr<MetricsHttpServer>(new MetricsHttpServer(std::move(impl)));
}

int MetricsHttpServer::port() const { return impl_->port; }

std::string MetricsHttpServer::url() const {
  const bool v6 = impl_->host.find(':') != std::string::npos;
  return "http://" + (v6 ? "[" + impl_->host + "]" : impl_->host) + ":" +
         std::to_string(impl_->port) + "/metrics";
}

}  // namespace reacq::server
