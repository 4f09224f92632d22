// What the service's parts share (internal to server/): the state of one
// ReacquisitionService (engine, options, metrics, frame cache, worker pool, watch hub, counters)
// and small helpers. The parts: service.cc (the service, its streams' admission and shutdown),
// detect_reactor.cc, watch_reactor.cc with watch_hub.cc, frame_processing.cc, unary_handlers.cc.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "core/engine/reacquirer.h"
#include "reacq/v1/reacq.grpc.pb.h"
#include "server/auth.h"
#include "core/common/clock.h"
#include "server/convert.h"
#include "server/frame_cache.h"
#include "server/metrics.h"
#include "server/server.h"
#include "server/watch_hub.h"
#include "server/worker_pool.h"

namespace reacq::server {

double MsSince(std::chrono::steady_clock::time_point t0);
// A client's string as it may appear in a log line: control characters (a refused name may
// hold some) become '?', and it is cut at 80 bytes.
std::string ForLog(const std::string& text);
// The person a call is made for, as a gateway (reacq-tablet) names them in the metadata
// reacq-user, for the log lines of mutations: "-" when absent. The name is the client's claim,
// as trustworthy as the client's token; ForLog'd, and with no spaces.
std::string UserForLog(const grpc::ServerContext& context);

// Everything the handlers and reactors share.
// In a fleet (a shared store), Watch needs a frame of its camera on this server within this
// long: a robot streams at 2-3 Hz, so 10 s of silence means its stream is elsewhere, or over.
inline constexpr double kWatchRecentFrameS = 10.0;

struct ServiceState {
  ServiceState(Reacquirer* engine_in, const ServerOptions& options_in, Metrics* metrics_in)
      : engine(engine_in),
        options(options_in),
        metrics(metrics_in),
        frame_limits{options_in.limits.max_image_width_px, options_in.limits.max_image_height_px},
        cache(options_in.limits.frame_cache_per_camera, options_in.limits.frame_cache_bytes),
        pool(options_in.limits.workers),
        started_ns(WallClockNs()),
        tokens(options_in.tokens) {}

  // Decodes, validates and detects one frame; fills everything of `out` but the drop counts.
  // A frame carrying a calibration (which replaces the camera's) is PERMISSION_DENIED unless
  // `may_calibrate` (the stream's token has the admin scope, as RegisterCamera needs).
  Status ProcessFrame(const v1::Frame& proto, int64_t receive_ns, uint64_t stream_id,
                      bool may_calibrate, v1::DetectResponse* out);

  // Stream bookkeeping: false (with the status to finish with) when the stream is refused.
  bool AdmitStream(bool detect, grpc::Status* refusal);
  void StreamDone(bool detect);
  // OK when the call may run `method` (its name in reacq.v1.Reacquisition): always when no
  // token file is set; else UNAUTHENTICATED / PERMISSION_DENIED (server/auth.h).
  grpc::Status Authorize(const grpc::ServerContextBase& context, const char* method) const;
  // Whether the call's token has the admin scope (true when the server has no tokens). Logs
  // nothing.
  bool HasAdminScope(const grpc::ServerContextBase& context) const;
  template <typename Fn>
  void UpdateStats(Fn fn) {
    std::lock_guard<std::mutex> lock(stats_mutex);
    fn(stats);
  }

  // Whether a frame of `camera_id` was processed here in the last kWatchRecentFrameS.
  bool ReceivedRecently(const std::string& camera_id) const;
  void NoteFrameReceived(const std::string& camera_id);

  Reacquirer* const engine;
  const ServerOptions options;
  bool shared_store = false;  // set once, before serving
  Metrics* const metrics;  // the server's (server/metrics_series.h names the series)
  const FrameLimits frame_limits;
  FrameCache cache;
  WorkerPool pool;
  WatchHub hub;
  const int64_t started_ns;
  // The token table (nullptr = no authentication); replaced whole by SetTokens (SIGHUP), read
  // with std::atomic_load.
  std::shared_ptr<const TokenTable> tokens;
  std::atomic<uint64_t> next_frame_id{1};
  std::atomic<int64_t> queued_bytes{0};   // all Detect streams' waiting frames, request bytes
  std::atomic<int64_t> queued_frames{0};  // all Detect streams' waiting frames
  std::atomic<int> teaching{0};           // Teach calls admitted (running or waiting)
  std::atomic<uint64_t> next_stream_id{1};

  mutable std::mutex recent_mutex;
  std::map<std::string, std::chrono::steady_clock::time_point> last_frame_at;  // per camera

  mutable std::mutex stats_mutex;
  std::condition_variable streams_done;
  bool shutting_down = false;  // guarded by stats_mutex
  ServerStats stats;           // guarded by stats_mutex
};

// A stream refused before it started.
template <typename Reactor>
class RefusedReactor final : public Reactor {
 public:
  explicit RefusedReactor(const grpc::Status& status) { this->Finish(status); }
  void OnDone() override { delete this; }
};

}  // namespace reacq::server
