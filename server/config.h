// reacq-server's configuration: built-in defaults, then a configuration file, then flags (each
// overriding the one before). The file is INI-like (see deploy/reacq-server.conf):
//
//   # comment
//   [server]   listen, db, log_level, shutdown_grace_s, tls_cert, tls_key, tls_client_ca,
//              tls_reload_interval_s, auth_tokens, allow_insecure_network, allow_no_auth,
//              metrics_listen, metrics_allow_network
//   [limits]   the fields of ServerLimits (max_detect_streams, queue_depth, ...)
//   [engine]   preset ("default" or "paper"), then any engine option by name (s_min, t_d, ...)
//
// Engine options go through core's SetOption/DescribeOptions, so the file, the flags and the
// tools share one table of names; an unknown key is an error naming the file and line.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "core/common/status.h"
#include "core/engine/options.h"
#include "server/server.h"

namespace reacq::server {

// The value of `db` that runs without persistence (objects live in memory only).
inline constexpr const char* kInMemoryDatabase = ":memory:";

struct ServerConfig {
  std::string listen_address = "127.0.0.1:50051";
  std::string db_path;             // "" = DefaultDatabasePath(); kInMemoryDatabase = no persistence
  std::string log_level = "info";  // trace, debug, info, warn, error, off
  double shutdown_grace_s = 5.0;
  TlsOptions tls;
  std::string auth_tokens_path;  // "" = no authentication
  bool allow_insecure_network = false;
  bool allow_no_auth = false;          // ServerOptions::allow_no_auth
  bool metrics_allow_network = false;  // ServerOptions::metrics_allow_network
  std::string metrics_listen;  // "" = no metrics endpoint (ServerOptions::metrics_listen)
  std::string preset = "default";
  // Engine options by name, applied in order on top of the preset.
  std::vector<std::pair<std::string, std::string>> engine_settings;
  ServerLimits limits;
};

// Applies INI `text` (from `source`, named in errors with the line number) to `config`.
Status ApplyConfigText(const std::string& text, const std::string& source, ServerConfig* config);
// Reads and applies a file. NOT_FOUND when it cannot be read.
Status ApplyConfigFile(const std::string& path, ServerConfig* config);

// The preset with engine_settings applied, validated (Check()).
StatusOr<EngineOptions> EngineOptionsFromConfig(const ServerConfig& config);

// The database path with the default applied and a leading "~/" expanded.
std::string ResolveDatabasePath(const ServerConfig& config);

enum class ServerAction { kRun, kHelp, kVersion, kPrintConfig, kListOptions, kMigrate };

struct CommandLine {
  ServerAction action = ServerAction::kRun;
  ServerConfig config;
  std::string port_file;  // --port-file: where to write the port once listening (scripts)
};

// `args` without the program name. --config is applied first wherever it appears, then the
// other flags in order. INVALID_ARGUMENT naming the flag for anything malformed.
StatusOr<CommandLine> ParseCommandLine(const std::vector<std::string>& args);

std::string UsageText();
// The effective configuration as a configuration file (for --print-config).
std::string ConfigToText(const ServerConfig& config, const EngineOptions& engine);

}  // namespace reacq::server
