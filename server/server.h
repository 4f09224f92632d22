// reacq-server as a library: the gRPC service (reacq.v1.Reacquisition, grpc.health.v1.Health,
// server reflection) over one Reacquirer engine and its ObjectStore. The header shows no gRPC
// types: Start(options, store) listens (port 0 picks a free port, for tests), port() says where.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "core/common/status.h"
#include "core/engine/options.h"
#include "core/store/object_store.h"
#include "server/auth.h"

namespace reacq {
class Reacquirer;
}  // namespace reacq

namespace reacq::server {

struct ServerLimits {
  int max_detect_streams = 16;  // concurrent Detect streams; more get RESOURCE_EXHAUSTED
  int max_watch_streams = 16;   // concurrent Watch streams; more get RESOURCE_EXHAUSTED
  int queue_depth = 4;          // frames waiting per Detect stream; beyond, the oldest is dropped
  int max_image_width_px = 4096;
  int max_image_height_px = 4096;
  // Largest request accepted (an encoded or raw frame); gRPC refuses larger ones with
  // RESOURCE_EXHAUSTED. Default: a raw 4096x4096 BGRA frame plus headroom.
  int64_t max_message_bytes = 68 * 1024 * 1024;
  int frame_cache_per_camera = 8;  // processed frames kept per camera for Teach's frame_ref
  int64_t frame_cache_bytes = 256 * 1024 * 1024;  // all cameras together, decoded pixels
  int workers = 0;                                // threads processing frames; 0 = one per CPU core
  int watch_jpeg_quality = 80;                    // of the frames sent to Watch streams, 1..100
  // Teach calls admitted at once (running on the worker pool or waiting for it); more get
  // RESOURCE_EXHAUSTED. Teach runs on the same pool as frames, so at most `workers` SIFT
  // extractions run at once whatever the load.
  int max_concurrent_teach = 2;
  // Frames waiting in all Detect streams' queues together, bytes of their requests; a frame
  // that would exceed it drops its stream's oldest waiting frame, or itself (counted as dropped).
  int64_t max_queued_bytes = 256 * 1024 * 1024;
  Status Check() const;
};

// TLS of the listening port. The files are watched (gRPC's FileWatcherCertificateProvider):
// replacing them takes effect within reload_interval_s, without a restart. Replace the
// certificate and the key together (write both, then rename them into place).
struct TlsOptions {
  std::string cert_file;       // PEM certificate chain of the server
  std::string key_file;        // PEM private key of cert_file
  std::string client_ca_file;  // PEM CA bundle: when set, clients must present a certificate it
                               // signed (mutual TLS)
  int reload_interval_s = 60;  // how often the files are checked for changes
  bool enabled() const { return !cert_file.empty(); }
  Status Check() const;  // both files, readable, PEM, the key matching the certificate
};

// The documented worst case of the server's resident memory, bytes, as a formula of the limits
// (docs/MEMORY.md; GetServerInfo reports it as limits.memory_bound_bytes):
//   kBaseBytes                                  binary, libraries, gRPC, allocator arenas
// + workers x (decoded frame + SIFT at the working size)
//       decoded frame = W x H x 5 (BGR + grey + the working copy), W x H = max image size
//       SIFT          = kSiftBytesPerWorkingPixel x working pixels, working pixels = the max
//                       image size scaled so that its longer side is max_working_side_px
// + max_queued_bytes                            requests waiting in the Detect queues
// + (max_detect_streams + max_concurrent_teach) x request in flight (being received or
//       processed), each <= max_message_bytes; counted at `typical_request_bytes` when given
// + frame_cache_bytes                           decoded frames kept for Teach by reference
// + stored model bytes                          ~ 450 B per stored keypoint (descriptor,
//                                               points, index copy)
// + tracks (engine.track.enabled)               track_max_cameras x kTrackBytesPerPixel x
//                                               working pixels: each camera's last frame copy
//                                               or pyramid and its tracks' frames (at most 2
//                                               distinct ones), + the backend's
//                                               TrackBackend::FrameBytesPerPixel (csrt: the last
//                                               frame's BGR image, 3);
//                                               + workers x (kDetectPyramidBytesPerPixel
//                                               [+ kNormaliseBytesPerPixel with
//                                               track_normalise_window_px > 0]) x working
//                                               pixels (each Detect's own pyramids)
// + static-scene keyframes (engine.track.enabled, new_view_static_keyframes K > 0)
//                                               track_max_cameras x K x max_features x
//                                               kKeyframeBytesPerKeypoint (max_features 0:
//                                               a keypoint per 4 working pixels)
// + per-track state (engine.track.enabled)     track_max_cameras x track_max_per_camera x
//                                               (kTrackStateBytes + 24 B x track_max_points
//                                               + kRingPointBytes x track_ring_max_points
//                                               + the backend's TrackBackend::BytesPerTrack:
//                                               csrt's model, 8 MB)
// `typical_request_bytes` = 0 counts every request at max_message_bytes (the true worst case).
inline constexpr int64_t kBaseBytes = 160LL * 1024 * 1024;
inline constexpr int64_t kSiftBytesPerWorkingPixel = 240;  // measured: 384 MB at 1600x1200
// Three grey images + Lucas-Kanade pyramids (2.6 MB + 3.5 MB at 1600x1200, 3.2 B/px each): the
// camera's last frame, kept to seed its detections' tracks, and the at most two distinct frames
// its tracks sit on (a Teach seeds its track on its own frame; LimitTrackFrames in
// core/engine/reacquirer.cc), rounded up. Session 14: 4 before, which counted one frame.
inline constexpr int64_t kTrackBytesPerPixel = 10;
// A worker's Detect builds its frame's grey image + pyramid (3.2 B/px) before it replaces the
// camera's: per worker, rounded up.
inline constexpr int64_t kDetectPyramidBytesPerPixel = 4;
// A track's own state: its two appearance patches (the verified one and its last frame's, 40 px,
// float + mask: 8 KB each), its copy of the teach gesture (up to 1,024 vertices: 16 KB) and its
// bookkeeping, rounded up; its points are counted apart (24 B each: the point and Lucas-Kanade's
// forward and back copies), and so are its ring corners (kRingPointBytes each).
inline constexpr int64_t kTrackStateBytes = 40 * 1024;
// A ring corner (TrackOptions::ring_max_points): 32 B in the track and 32 B in its prediction.
inline constexpr int64_t kRingPointBytes = 64;
// A Detect whose tracks fall back to contrast-normalised frames (track_normalise_window_px)
// keeps the normalised pyramid of each frame they use, built once for all of them
// (NormalisedFrames: up to the two frames the camera's tracks sit on and this one, 3 x 2.4
// B/px), and while it builds one, that frame's normalised image and two float images (9 B/px):
// per worker, rounded up.
inline constexpr int64_t kNormaliseBytesPerPixel = 17;
// A kept frame keypoint: position (16 B), size and response (8 B), descriptor (128 B).
inline constexpr int64_t kKeyframeBytesPerKeypoint = 152;
int64_t WorstCaseRssBytes(const ServerLimits& limits, const EngineOptions& engine, int workers,
                          int64_t stored_keypoints, int64_t typical_request_bytes = 0);

struct ServerOptions {
  std::string listen_address = "127.0.0.1:50051";  // host:port; port 0 = any free port
  EngineOptions engine = EngineOptions::Defaults();
  ServerLimits limits;
  std::string store_description = "memory";  // reported by GetServerInfo, e.g. "sqlite:PATH"
  double shutdown_grace_s = 5.0;             // Shutdown() lets running calls finish for this long
  TlsOptions tls;                            // none = plaintext
  // Start() refuses a non-loopback listen address without TLS unless this is set: tokens and
  // images would cross the network in clear text.
  bool allow_insecure_network = false;
  // Start() refuses a non-loopback listen address without tokens unless this is set: anyone who
  // reaches it could teach, rename and delete (issue 32).
  bool allow_no_auth = false;
  // Start() refuses a non-loopback metrics_listen unless this is set: the endpoint is plain HTTP
  // without authentication (counts, timings, camera ids).
  bool metrics_allow_network = false;
  // "" = no metrics endpoint; else HOST:PORT (":PORT" or "PORT" = 127.0.0.1:PORT; port 0 = any
  // free port) serving GET /metrics in the Prometheus text format (server/server_metrics.h).
  std::string metrics_listen;
  // nullptr = no authentication; else every reacq.v1 call needs a token (server/auth.h).
  std::shared_ptr<const TokenTable> tokens;

  // Detect's writes (grown views, last-seen) are queued and committed off the engine's lock
  // (core/store/write_behind.h). false commits them under the lock, as before issue 31: only
  // for reacq-bench --store-fps's comparison, not a deployer's setting.
  bool write_behind = true;

  // Tests only (fault injection): called with "frame" before the engine processes a frame and
  // with "teach" before it teaches; it may throw, as an allocation inside SIFT might.
  std::function<void(const std::string& where)> fault_hook;
};

// Counters and high-water marks, for GetServerInfo, logs and tests.
struct ServerStats {
  int active_detect_streams = 0;
  int active_watch_streams = 0;
  int64_t frames_received = 0;
  int64_t frames_processed = 0;
  int64_t frames_dropped = 0;
  // Frames answered with an error_code (a fault or allocation failure of the server's).
  int64_t frames_failed = 0;
  int64_t streams_refused = 0;
  // The most frames ever waiting in one Detect stream's queue (<= queue_depth).
  int max_queued_frames_per_stream = 0;
  // The most responses ever held by one Detect stream (the one being written plus the one
  // waiting for it; <= 2): what bounds the server's memory when a client reads slowly.
  int max_buffered_responses_per_stream = 0;
  // Times a processed response had to wait because the previous write had not completed.
  int64_t write_waits = 0;
};

class ReacqServer {
 public:
  // Creates the engine on `store` (loading every stored object; the store must outlive the
  // server; nullptr = no persistence) and starts listening. Errors: INVALID_ARGUMENT (bad
  // options, a non-loopback address without TLS or allow_insecure_network, unusable TLS
  // files), UNAVAILABLE (cannot listen on the address), the store's load errors.
  static StatusOr<std::unique_ptr<ReacqServer>> Start(const ServerOptions& options,
                                                      ObjectStore* store);
  ~ReacqServer();  // Shutdown() and Wait()
  ReacqServer(const ReacqServer&) = delete;
  ReacqServer& operator=(const ReacqServer&) = delete;

  int port() const;
  // "127.0.0.1:50051" with the actual port.
  std::string address() const;
  int num_objects() const;
  ServerStats stats() const;
  // What GET /metrics serves (also without --metrics-listen).
  std::string RenderMetrics() const;
  // The metrics endpoint's port; 0 when there is none.
  int metrics_port() const;
  // The engine the service runs on (e.g. to apply other servers' changes to a shared store).
  Reacquirer* engine() const;

  // Replaces the token table (a reloaded --auth-tokens file) for calls that start from now on.
  // INVALID_ARGUMENT for nullptr: authentication cannot be switched off while running.
  Status ReplaceTokens(std::shared_ptr<const TokenTable> tokens);

  // Stops accepting calls, lets running ones finish for up to shutdown_grace_s, then cancels
  // the rest. Idempotent and thread-safe (a signal-watching thread may call it).
  void Shutdown();
  // Blocks until Shutdown() has completed.
  void Wait();

 private:
  struct Impl;
  explicit ReacqServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// True for addresses only this machine can reach: localhost, 127.0.0.0/8, [::1], unix: sockets.
bool IsLoopbackAddress(const std::string& listen_address);

// What Start() checks first: the TLS files (readable PEM, the key matching the certificate),
// that a non-loopback address has TLS or allow_insecure_network and tokens or allow_no_auth, and
// that a non-loopback metrics_listen has metrics_allow_network. INVALID_ARGUMENT saying why and
// what to do.
Status CheckSecurity(const ServerOptions& options);

// While the object database cannot be reached at start: listens on `address` with only
// grpc.health.v1, which says NOT_SERVING, so that probes and clients see the server is starting.
// With the same TLS as the real server (`tls`, when enabled): no plaintext port meanwhile.
// The real server then binds the same port (gRPC sets SO_REUSEPORT) before this one stops.
class StartingUpServer {
 public:
  static StatusOr<std::unique_ptr<StartingUpServer>> Start(const std::string& address,
                                                           const TlsOptions& tls = {});
  ~StartingUpServer();
  StartingUpServer(const StartingUpServer&) = delete;
  StartingUpServer& operator=(const StartingUpServer&) = delete;
  int port() const { return port_; }

 private:
  struct Impl;
  explicit StartingUpServer(std::unique_ptr<Impl> impl, int port);
  std::unique_ptr<Impl> impl_;
  int port_;
};

// The server's version ("0.1.0").
const char* ServerVersion();

}  // namespace reacq::server
