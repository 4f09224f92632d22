// client/common: number parsing, status names and error lines shared by the client programs.
#include <gtest/gtest.h>

#include <limits>
#include <sstream>

#include "client/common/status.h"
#include "core/common/numbers.h"

namespace reacq::client {
namespace {

TEST(ParseDouble, WholeTextOnly) {
  double v = 0;
  EXPECT_TRUE(ParseDouble("1.5", &v));
  EXPECT_EQ(v, 1.5);
  EXPECT_TRUE(ParseDouble("-2e3", &v));
  EXPECT_EQ(v, -2000);
  for (const char* bad : {"", " 1", "1 ", "1x", "nan", "inf", "1e999", "--1", "0x"}) {
    v = 7;
    EXPECT_FALSE(ParseDouble(bad, &v)) << bad;
    EXPECT_EQ(v, 7) << bad << ": unchanged on failure";
  }
}

TEST(ParseInt64, WholeTextOnly) {
  int64_t v = 0;
  EXPECT_TRUE(ParseInt64("42", &v));
  EXPECT_EQ(v, 42);
  EXPECT_TRUE(ParseInt64("-7", &v));
  EXPECT_EQ(v, -7);
  EXPECT_TRUE(ParseInt64("9223372036854775807", &v));
  EXPECT_EQ(v, std::numeric_limits<int64_t>::max());
  for (const char* bad : {"", "4.2", "1e3", " 1", "1 ", "9223372036854775808", "x"}) {
    EXPECT_FALSE(ParseInt64(bad, &v)) << bad;
  }
}

TEST(StatusCodeName, CanonicalNames) {
  EXPECT_EQ(StatusCodeName(grpc::StatusCode::OK), "OK");
  EXPECT_EQ(StatusCodeName(grpc::StatusCode::UNKNOWN), "UNKNOWN");
  EXPECT_EQ(StatusCodeName(grpc::StatusCode::ALREADY_EXISTS), "ALREADY_EXISTS");
  EXPECT_EQ(StatusCodeName(grpc::StatusCode::UNAUTHENTICATED), "UNAUTHENTICATED");
  EXPECT_EQ(StatusCodeName(static_cast<grpc::StatusCode>(42)), "CODE_42");
}

TEST(DescribeError, NamesTheCodeAndHintsWhenUnreachable) {
  ChannelOptions channel;
  channel.address = "robot:50051";
  EXPECT_EQ(DescribeError(grpc::Status(grpc::StatusCode::NOT_FOUND, "no object 3"), channel),
            "NOT_FOUND: no object 3");
  const std::string unreachable =
      DescribeError(grpc::Status(grpc::StatusCode::UNAVAILABLE, "refused"), channel);
  EXPECT_EQ(unreachable,
            "cannot reach reacq-server at robot:50051 (UNAVAILABLE: refused); if the server "
            "uses TLS, give --tls-ca FILE");
  channel.tls_ca_file = "ca.crt";
  EXPECT_EQ(DescribeError(grpc::Status(grpc::StatusCode::UNAVAILABLE, "refused"), channel),
            "cannot reach reacq-server at robot:50051 (UNAVAILABLE: refused)");
  EXPECT_EQ(DescribeError(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "x"), channel, 5),
            "DEADLINE_EXCEEDED: no answer from robot:50051 within 5 s (--timeout)");
  std::ostringstream err;
  EXPECT_EQ(PrintError(err, "reacqctl", grpc::Status(grpc::StatusCode::INTERNAL, "boom"), channel,
                       "a.png"),
            kExitFailed);
  EXPECT_EQ(err.str(), "reacqctl: a.png: INTERNAL: boom\n");
}

TEST(ExitCodes, Documented) {
  EXPECT_NE(ExitCodesHelp().find("2 usage error"), std::string::npos);
  EXPECT_EQ(ExitCodesHelp().find("3 not grounded"), std::string::npos);
  EXPECT_NE(ExitCodesHelp(true).find("3 not grounded"), std::string::npos);
}

}  // namespace
}  // namespace reacq::client
