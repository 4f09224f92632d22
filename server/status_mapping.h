// The one mapping from the engine's and the server's reacq::Status to the gRPC status a client
// sees. Every RPC handler returns through it, so that a code means the same everywhere
// (see the table in proto/reacq/v1/reacq.proto).
#pragma once

#include <grpcpp/support/status.h>

#include "core/common/status.h"

namespace reacq::server {

grpc::StatusCode ToGrpcCode(StatusCode code);
// The code mapped by ToGrpcCode, with the message unchanged.
grpc::Status ToGrpcStatus(const Status& status);

}  // namespace reacq::server
