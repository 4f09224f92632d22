#include "client/common/status.h"

#include <ostream>
#include <sstream>

#include "core/common/rpc_codes.h"

namespace reacq::client {

std::string ExitCodesHelp(bool not_grounded) {
  std::string out =
      "Exit status: 0 ok; 1 the operation failed (the server refused or is unreachable, a file "
      "could not be read); 2 usage error (malformed command line)";
  if (not_grounded) out += "; 3 not grounded";
  return out + ".\n";
}

std::string StatusCodeName(grpc::StatusCode code) { return RpcCodeName(static_cast<int>(code)); }

std::string DescribeError(const grpc::Status& status, const ChannelOptions& channel,
                          double timeout_s) {
  const std::string code = StatusCodeName(status.error_code());
  std::ostringstream out;
  if (status.error_code() == grpc::StatusCode::UNAVAILABLE) {
    out << "cannot reach reacq-server at " << channel.address << " (" << code << ": "
        << status.error_message() << ")"
        << (channel.tls() ? "" : "; if the server uses TLS, give --tls-ca FILE");
  } else if (status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED && timeout_s > 0) {
    out << code << ": no answer from " << channel.address << " within " << timeout_s
        << " s (--timeout)";
  } else {
    out << code << ": " << status.error_message();
  }
  return out.str();
}

int PrintError(std::ostream& err, const std::string& program, const grpc::Status& status,
               const ChannelOptions& channel, const std::string& what, double timeout_s) {
  err << program << ": " << (what.empty() ? "" : what + ": ")
      << DescribeError(status, channel, timeout_s) << "\n";
  return kExitFailed;
}

}  // namespace reacq::client
