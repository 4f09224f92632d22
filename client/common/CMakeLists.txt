# client/common: what every client shares when it talks to reacq-server: one channel builder
# (address, message size limits matching the server's, TLS / mutual TLS, the bearer token) and
# the flags that set it (--server, --tls-ca, --tls-cert, --tls-key, --tls-server-name,
# --token-file; env REACQ_TOKEN).
find_package(gRPC CONFIG REQUIRED)
reacq_library(reacq_client_common SOURCES channel.cc DEPS reacq_common gRPC::grpc++)
