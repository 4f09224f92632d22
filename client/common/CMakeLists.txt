# client/common: what every client shares when it talks to reacq-server: one channel builder
# (address, message size limits matching the server's, TLS / mutual TLS, the bearer token) and
# the flags that set it (--server, --tls-ca, --tls-cert, --tls-key, --tls-server-name,
# --token-file; env REACQ_TOKEN).
find_package(gRPC CONFIG REQUIRED)
# Also the exit codes, status names and error lines (status.h), the JSON form of each message
# (json.h); number parsing is core/common/numbers.h.
find_package(nlohmann_json 3 REQUIRED)
reacq_library(reacq_client_common SOURCES channel.cc status.cc json.cc
  DEPS reacq_common reacq_flags reacq_proto gRPC::grpc++ nlohmann_json::nlohmann_json)
