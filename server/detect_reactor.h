// The Detect stream's reactor (internal to server/): frames in, one response per processed
// frame out, bounded everywhere (detect_reactor.cc says how).
#pragma once

#include <grpcpp/grpcpp.h>

#include "reacq/v1/reacq.grpc.pb.h"

namespace reacq::server {

struct ServiceState;

// A reactor for an admitted Detect stream; it deletes itself when done (OnDone).
grpc::ServerBidiReactor<v1::DetectRequest, v1::DetectResponse>* NewDetectReactor(
    ServiceState* state, grpc::CallbackServerContext* context);

}  // namespace reacq::server
