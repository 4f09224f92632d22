// reacq-bench's optional parts that need the server library: frames/s through an in-process
// reacq-server on loopback, and loading a database through the SQLite store. Built from
// bench_server.cc when the server's CMake targets exist, else from bench_server_stub.cc (the
// figures are then reported as unavailable).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/engine/options.h"
#include "core/store/object_store.h"

namespace reacq::bench {

// Frames per second of `streams` workers, from the times (ms, one clock) at which each worker
// finished each frame. The interval runs from when every worker has finished `warmup` frames to
// when the first worker finished its last; frames finished inside it are counted.
double FpsFromFinishTimes(const std::vector<std::vector<double>>& finish_ms, int warmup);

struct StreamRun {
  int streams = 0;
  double fps = 0.0;  // total over all streams
  int64_t responses = 0;
  int64_t frames_dropped = 0;      // reported by the server (should be 0: bounded window)
  double processing_ms = 0.0;      // mean of the server's processing_ms (decode + detection)
  double client_latency_ms = 0.0;  // mean send -> response
};

struct ServerBenchResult {
  std::string address;
  StreamRun one;
  StreamRun two;
};

// TLS for the server figures (reacq-bench --tls-cert/--tls-key/--tls-ca): the in-process server
// serves TLS with cert/key and the streams trust ca. Empty = plaintext.
struct BenchTls {
  std::string cert_file;
  std::string key_file;
  std::string ca_file;
  bool enabled() const { return !cert_file.empty(); }
};

// Whether this build has the server library (else every call below is UNAVAILABLE).
bool ServerBenchAvailable();

// Starts an in-process reacq-server over `store` on 127.0.0.1:0 with `engine` options and
// streams `jpegs` (cycled, `frames_per_stream` each) over one, then two Detect streams through
// the generated stub, keeping `window` frames in flight per stream (<= the server's queue
// depth, so that none is dropped).
StatusOr<ServerBenchResult> RunServerBench(const EngineOptions& engine, ObjectStore* store,
                                           const std::vector<std::string>& jpegs,
                                           int frames_per_stream, int window, int warmup,
                                           const BenchTls& tls = BenchTls());

// The server's SQLite store at `path` (created when missing), or UNAVAILABLE.
StatusOr<std::unique_ptr<ObjectStore>> OpenSqliteStore(const std::string& path);
// The server's PostgreSQL store on `uri` (postgresql://...), or UNAVAILABLE.
StatusOr<std::unique_ptr<ObjectStore>> OpenPostgresStore(const std::string& uri);

}  // namespace reacq::bench
