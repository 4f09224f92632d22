// The gRPC service reacq.v1.Reacquisition over one engine (internal to server/; the public
// face is server.h). Unary calls use the synchronous API (they run on gRPC's sync thread pool
// and may take a while: Teach extracts features). Detect and Watch are callback reactors with
// one write in flight; frames are processed on a WorkerPool, never on gRPC's threads.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>

#include "core/engine/reacquirer.h"
#include "reacq/v1/reacq.grpc.pb.h"
#include "server/server.h"

namespace reacq::server {

struct ServiceState;
class Metrics;

using ServiceBase = v1::Reacquisition::WithCallbackMethod_Detect<
    v1::Reacquisition::WithCallbackMethod_Watch<v1::Reacquisition::Service>>;

class ReacquisitionService final : public ServiceBase {
 public:
  // `engine` and `metrics` (whose series it declares: server/server_metrics.h) must outlive the
  // service.
  // `shared_store`: the object store is shared with other servers (a fleet on PostgreSQL), where
  // what is per server (Watch, the frame cache behind Teach frame_ref) is refused clearly when
  // this server does not receive the camera's frames.
  ReacquisitionService(Reacquirer* engine, const ServerOptions& options, Metrics* metrics,
                       bool shared_store = false);
  ~ReacquisitionService() override;

  grpc::Status Teach(grpc::ServerContext* context, const v1::TeachRequest* request,
                     v1::TeachResponse* response) override;
  grpc::Status QueryByName(grpc::ServerContext* context, const v1::QueryByNameRequest* request,
                           v1::ObjectInfo* response) override;
  grpc::Status ListObjects(grpc::ServerContext* context, const v1::ListObjectsRequest* request,
                           v1::ListObjectsResponse* response) override;
  grpc::Status GetObject(grpc::ServerContext* context, const v1::GetObjectRequest* request,
                         v1::ObjectInfo* response) override;
  grpc::Status RenameObject(grpc::ServerContext* context, const v1::RenameObjectRequest* request,
                            v1::ObjectInfo* response) override;
  grpc::Status DeleteObject(grpc::ServerContext* context, const v1::DeleteObjectRequest* request,
                            v1::DeleteObjectResponse* response) override;
  grpc::Status RegisterCamera(grpc::ServerContext* context,
                              const v1::RegisterCameraRequest* request,
                              v1::RegisterCameraResponse* response) override;
  grpc::Status GetServerInfo(grpc::ServerContext* context, const v1::GetServerInfoRequest* request,
                             v1::ServerInfo* response) override;

  grpc::ServerBidiReactor<v1::DetectRequest, v1::DetectResponse>* Detect(
      grpc::CallbackServerContext* context) override;
  grpc::ServerWriteReactor<v1::WatchResponse>* Watch(grpc::CallbackServerContext* context,
                                                     const v1::WatchRequest* request) override;

  // Refuses new streams (UNAVAILABLE) and ends the Watch streams; before Server::Shutdown.
  void BeginShutdown();
  // After Server::Shutdown: waits until every stream reactor is done, then stops the workers.
  void FinishShutdown();
  ServerStats stats() const;
  int num_workers() const;
  // Replaces the token table for calls that start from now on (thread-safe).
  void SetTokens(std::shared_ptr<const TokenTable> tokens);

 private:
  std::unique_ptr<ServiceState> state_;
};

}  // namespace reacq::server
