#include "server/status_mapping.h"

#include <gtest/gtest.h>

namespace reacq::server {
namespace {

struct Row {
  StatusCode core;
  grpc::StatusCode grpc;
};

class StatusMappingTest : public ::testing::TestWithParam<Row> {};

TEST_P(StatusMappingTest, MapsTheCodeAndKeepsTheMessage) {
  const Row row = GetParam();
  const Status status(row.core, "what was wrong");
  EXPECT_EQ(ToGrpcCode(row.core), row.grpc);
  const grpc::Status mapped = ToGrpcStatus(status);
  EXPECT_EQ(mapped.error_code(), row.grpc);
  EXPECT_EQ(mapped.error_message(), "what was wrong");
}

INSTANTIATE_TEST_SUITE_P(
    EveryCode, StatusMappingTest,
    ::testing::Values(Row{StatusCode::kInvalidArgument, grpc::StatusCode::INVALID_ARGUMENT},
                      Row{StatusCode::kNotFound, grpc::StatusCode::NOT_FOUND},
                      Row{StatusCode::kAlreadyExists, grpc::StatusCode::ALREADY_EXISTS},
                      Row{StatusCode::kFailedPrecondition, grpc::StatusCode::FAILED_PRECONDITION},
                      Row{StatusCode::kResourceExhausted, grpc::StatusCode::RESOURCE_EXHAUSTED},
                      Row{StatusCode::kUnavailable, grpc::StatusCode::UNAVAILABLE},
                      Row{StatusCode::kDataLoss, grpc::StatusCode::DATA_LOSS},
                      Row{StatusCode::kInternal, grpc::StatusCode::INTERNAL},
                      Row{StatusCode::kPermissionDenied, grpc::StatusCode::PERMISSION_DENIED}));

TEST(StatusMapping, OkIsOkWithoutMessage) {
  const grpc::Status mapped = ToGrpcStatus(Status::Ok());
  EXPECT_TRUE(mapped.ok());
  EXPECT_EQ(mapped.error_message(), "");
}

TEST(StatusMapping, AnUnmappedCodeIsAnErrorNotOk) {
  // A code added to reacq::StatusCode without a row in the mapping must not become OK.
  const auto unknown = static_cast<StatusCode>(1000);
  EXPECT_EQ(ToGrpcCode(unknown), grpc::StatusCode::UNKNOWN);
  EXPECT_FALSE(ToGrpcStatus(Status(unknown, "x")).ok());
}

}  // namespace
}  // namespace reacq::server
