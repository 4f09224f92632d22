// What every client program says the same way: the exit codes, the canonical names of gRPC
// status codes, and the one-line message for a failed call (with the hints a user needs when
// the server cannot be reached).
#pragma once

#include <grpcpp/grpcpp.h>

#include <iosfwd>
#include <string>

#include "client/common/channel.h"

namespace reacq::client {

// Exit codes of every client program (reacqctl, reacq-stream, reacq-plan, reacq-tablet).
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailed = 1;       // the operation failed (server, file, network)
inline constexpr int kExitUsage = 2;        // malformed command line
inline constexpr int kExitNotGrounded = 3;  // reacq-plan: the command was not grounded

// The "Exit status" paragraph of a program's --help. `not_grounded` adds the planner's 3.
std::string ExitCodesHelp(bool not_grounded = false);

// "UNAUTHENTICATED", "PERMISSION_DENIED", ...: the canonical name of a gRPC status code
// ("CODE_17" outside the known range).
std::string StatusCodeName(grpc::StatusCode code);

// One line for a failed call: "CODE: message"; for UNAVAILABLE "cannot reach reacq-server at
// ADDR (UNAVAILABLE: ...)" with the TLS hint on a plaintext channel; for DEADLINE_EXCEEDED
// "no answer from ADDR within S s (--timeout)" when timeout_s > 0.
std::string DescribeError(const grpc::Status& status, const ChannelOptions& channel,
                          double timeout_s = 0);

// Prints "PROGRAM: [WHAT: ]DescribeError(...)" and a newline to `err`; returns kExitFailed.
int PrintError(std::ostream& err, const std::string& program, const grpc::Status& status,
               const ChannelOptions& channel, const std::string& what = "", double timeout_s = 0);

}  // namespace reacq::client
