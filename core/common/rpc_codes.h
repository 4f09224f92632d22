// The canonical names of gRPC's status codes ("INVALID_ARGUMENT", ...), by number: the one table
// the server (metrics labels, logs) and the client programs (error lines) print. The numbers are
// part of the gRPC protocol (grpc/status.h), so this needs no gRPC header.
#pragma once

#include <string>

namespace reacq {

// "OK" for 0 ... "UNAUTHENTICATED" for 16; "CODE_<n>" outside that range.
std::string RpcCodeName(int code);

}  // namespace reacq
