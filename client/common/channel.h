// One channel builder for every client of reacq-server (reacqctl, reacq-stream, reacq-plan,
// reacq-tablet): the address, message size limits matching the server's, TLS (server
// authentication with --tls-ca, mutual TLS with --tls-cert/--tls-key) and the bearer token that
// is sent as `authorization: Bearer TOKEN` metadata on every call (unary and streaming).
//
// TLS is used when a CA or a client certificate is given; otherwise the channel is plaintext
// (the server's default, loopback only). The token comes from --token-file, else from the
// environment variable REACQ_TOKEN; it is never printed.
#pragma once

#include <grpcpp/grpcpp.h>

#include <CLI/CLI.hpp>
#include <cstdint>
#include <memory>
#include <string>

#include "core/common/status.h"

namespace reacq::client {

// The largest message a client sends or accepts: the server's default max_message_bytes (a raw
// 4096x4096 BGRA frame plus headroom); the server refuses larger requests itself.
inline constexpr int64_t kMaxMessageBytes = 68 * 1024 * 1024;

struct ChannelOptions {
  std::string address = "127.0.0.1:50051";
  std::string tls_ca_file;      // PEM CA bundle that signed the server's certificate
  std::string tls_cert_file;    // PEM client certificate chain, for mutual TLS
  std::string tls_key_file;     // PEM private key of tls_cert_file
  std::string tls_server_name;  // name to check in the server's certificate ("" = from address)
  std::string token_file;       // first non-comment line is the token ("" = REACQ_TOKEN, if set)
  int64_t max_message_bytes = kMaxMessageBytes;
  // For tests and benchmarks: a connection of its own rather than one shared per process.
  bool own_connection = false;

  bool tls() const { return !tls_ca_file.empty() || !tls_cert_file.empty(); }
};

// Adds the shared flags (--server, --tls-ca, --tls-cert, --tls-key, --tls-server-name,
// --token-file) to a program's flags (core/common/flags.h), writing into `options`.
void AddChannelFlags(CLI::App* app, ChannelOptions* options);

// The flags' help lines, indented for a usage text.
std::string ChannelFlagsHelp();

// The token: the first line of `path` that is neither blank nor a '#' comment, trimmed (the
// file may also hold "scope token" like the server's --auth-tokens file: then the last field).
// INVALID_ARGUMENT / NOT_FOUND with the path (never the token) when unreadable or empty.
StatusOr<std::string> ReadTokenFile(const std::string& path);
// --token-file if set, else $REACQ_TOKEN, else "" (no token).
StatusOr<std::string> ResolveToken(const ChannelOptions& options);

// Reads the files, builds the credentials and the channel (does not connect yet: the first
// call does). INVALID_ARGUMENT / NOT_FOUND naming the file for unreadable or incomplete
// options (a certificate without its key, ...).
StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const ChannelOptions& options);

// "plaintext", "TLS (CA FILE)" or "mutual TLS (...)", plus ", token" when one is sent: for the
// programs' start-up lines (never the token itself).
std::string DescribeChannel(const ChannelOptions& options);

}  // namespace reacq::client
