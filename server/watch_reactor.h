// The Watch stream's reactor (internal to server/): the latest processed frame of a camera,
// latest wins; a subscriber of the watch hub (server/watch_hub.h).
#pragma once

#include <grpcpp/grpcpp.h>

#include <string>

#include "reacq/v1/reacq.grpc.pb.h"

namespace reacq::server {

struct ServiceState;

// A reactor for an admitted Watch stream of `camera_id`; it subscribes to the hub, and
// unsubscribes and deletes itself when done (OnDone).
grpc::ServerWriteReactor<v1::WatchResponse>* NewWatchReactor(ServiceState* state,
                                                             grpc::CallbackServerContext* context,
                                                             std::string camera_id,
                                                             bool omit_image);

}  // namespace reacq::server
