// The server figures: an in-process ReacqServer on 127.0.0.1:0, driven through the generated
// stub over real loopback TCP, one channel (connection) per stream.
#include "tests/bench/bench_server.h"

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "reacq/v1/reacq.grpc.pb.h"
#include "server/server.h"
#include "server/store/postgres_object_store.h"
#include "server/store/sqlite_object_store.h"

namespace reacq::bench {
namespace {

double NowMs() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

struct StreamStats {
  std::vector<double> finish_ms;
  int64_t dropped = 0;
  double processing_ms_sum = 0.0;
  double latency_ms_sum = 0.0;
  Status status;
};

void RunOneStream(const std::string& address, const std::string& ca_pem, int stream_index,
                  const std::vector<std::string>& jpegs, int frames, int window, StreamStats* out) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  args.SetMaxSendMessageSize(-1);
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // a connection of its own per stream
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (!ca_pem.empty()) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = ca_pem;
    credentials = grpc::SslCredentials(ssl);
  }
  auto channel = grpc::CreateCustomChannel(address, credentials, args);
  auto stub = v1::Reacquisition::NewStub(channel);
  grpc::ClientContext context;
  auto stream = stub->Detect(&context);

  std::mutex mutex;
  std::condition_variable cv;
  int in_flight = 0;
  std::vector<double> sent_ms(static_cast<size_t>(frames), 0.0);
  std::thread writer([&] {
    for (int i = 0; i < frames; ++i) {
      {
        std::unique_lock<std::mutex> lock(mutex);
        cv.wait(lock, [&] { return in_flight < window; });
        ++in_flight;
        sent_ms[static_cast<size_t>(i)] = NowMs();
      }
      v1::DetectRequest request;
      v1::Frame* frame = request.mutable_frame();
      frame->set_camera_id("bench-" + std::to_string(stream_index));
      frame->set_timestamp_ns(1000000000LL * (i + 1));
      frame->set_sequence(static_cast<uint64_t>(i));
      frame->mutable_image()->set_encoded(
          jpegs[static_cast<size_t>(i + stream_index) % jpegs.size()]);
      if (!stream->Write(request)) break;
    }
    stream->WritesDone();
  });
  v1::DetectResponse response;
  while (stream->Read(&response)) {
    const double now = NowMs();
    out->finish_ms.push_back(now);
    out->dropped += static_cast<int64_t>(response.frames_dropped());
    out->processing_ms_sum += response.processing_ms();
    const uint64_t seq = response.sequence();
    if (seq < sent_ms.size()) out->latency_ms_sum += now - sent_ms[seq];
    {
      std::lock_guard<std::mutex> lock(mutex);
      --in_flight;
    }
    cv.notify_all();
  }
  writer.join();
  const grpc::Status status = stream->Finish();
  if (!status.ok()) {
    out->status = Unavailable("Detect stream " + std::to_string(stream_index) + ": " +
                              status.error_message());
  }
}

StatusOr<StreamRun> RunStreams(const std::string& address, const std::string& ca_pem, int streams,
                               const std::vector<std::string>& jpegs, int frames, int window,
                               int warmup) {
  std::vector<StreamStats> stats(static_cast<size_t>(streams));
  std::vector<std::thread> threads;
  for (int s = 0; s < streams; ++s) {
    threads.emplace_back(RunOneStream, address, std::cref(ca_pem), s, std::cref(jpegs), frames,
                         window, &stats[static_cast<size_t>(s)]);
  }
  for (auto& t : threads) t.join();
  StreamRun run;
  run.streams = streams;
  std::vector<std::vector<double>> finish;
  for (const StreamStats& s : stats) {
    if (!s.status.ok()) return s.status;
    finish.push_back(s.finish_ms);
    run.responses += static_cast<int64_t>(s.finish_ms.size());
    run.frames_dropped += s.dropped;
    run.processing_ms += s.processing_ms_sum;
    run.client_latency_ms += s.latency_ms_sum;
  }
  if (run.responses > 0) {
    run.processing_ms /= static_cast<double>(run.responses);
    run.client_latency_ms /= static_cast<double>(run.responses);
  }
  run.fps = FpsFromFinishTimes(finish, warmup);
  return run;
}

}  // namespace

bool ServerBenchAvailable() { return true; }

StatusOr<ServerBenchResult> RunServerBench(const EngineOptions& engine, ObjectStore* store,
                                           const std::vector<std::string>& jpegs,
                                           int frames_per_stream, int window, int warmup,
                                           const BenchTls& tls) {
  if (jpegs.empty()) return InvalidArgument("no frames to stream");
  std::string ca_pem;
  if (tls.enabled()) {
    std::ifstream in(tls.ca_file);
    if (!in) return InvalidArgument("cannot read --tls-ca " + tls.ca_file);
    std::ostringstream text;
    text << in.rdbuf();
    ca_pem = text.str();
  }
  server::ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.engine = engine;
  options.store_description = "memory (reacq-bench)";
  options.tls.cert_file = tls.cert_file;
  options.tls.key_file = tls.key_file;
  StatusOr<std::unique_ptr<server::ReacqServer>> srv = server::ReacqServer::Start(options, store);
  if (!srv.ok()) return srv.status();
  ServerBenchResult result;
  result.address = (*srv)->address();
  StatusOr<StreamRun> one =
      RunStreams(result.address, ca_pem, 1, jpegs, frames_per_stream, window, warmup);
  if (!one.ok()) return one.status();
  result.one = *one;
  StatusOr<StreamRun> two =
      RunStreams(result.address, ca_pem, 2, jpegs, frames_per_stream, window, warmup);
  if (!two.ok()) return two.status();
  result.two = *two;
  (*srv)->Shutdown();
  return result;
}

StatusOr<std::unique_ptr<ObjectStore>> OpenSqliteStore(const std::string& path) {
  SqliteStoreOptions options;
  options.synchronous_full = false;  // the bench measures loading, not durable writes
  StatusOr<std::unique_ptr<SqliteObjectStore>> store = SqliteObjectStore::Open(path, options);
  if (!store.ok()) return store.status();
  return std::unique_ptr<ObjectStore>(std::move(*store));
}

StatusOr<std::unique_ptr<ObjectStore>> OpenPostgresStore(const std::string& uri) {
  StatusOr<std::unique_ptr<PostgresObjectStore>> store = PostgresObjectStore::Open(uri);
  if (!store.ok()) return store.status();
  return std::unique_ptr<ObjectStore>(std::move(*store));
}

}  // namespace reacq::bench
