#include "server/config.h"

#include <algorithm>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>

#include <spdlog/spdlog.h>

#include "core/common/flags.h"
#include "core/common/numbers.h"
#include "server/metrics_http.h"
#include "server/store/postgres_object_store.h"
#include "server/store/sqlite_object_store.h"
#include "core/common/text.h"

namespace reacq::server {
namespace {

std::string Normalise(std::string key) {
  for (char& c : key) {
    if (c == '-') c = '_';
  }
  return key;
}

StatusOr<int64_t> ParseInt(const std::string& text, const std::string& what) {
  int64_t v = 0;
  if (!ParseInt64(text, &v)) return InvalidArgument(what + ": '" + text + "' is not an integer");
  return v;
}

StatusOr<double> ParseDouble(const std::string& text, const std::string& what) {
  double v = 0;
  if (!reacq::ParseDouble(text, &v)) {
    return InvalidArgument(what + ": '" + text + "' is not a number");
  }
  return v;
}

Status SetInt(int* field, const std::string& value, const std::string& what) {
  StatusOr<int64_t> v = ParseInt(value, what);
  if (!v.ok()) return v.status();
  if (*v < std::numeric_limits<int>::min() || *v > std::numeric_limits<int>::max()) {
    return InvalidArgument(what + ": " + value + " is out of range");
  }
  *field = static_cast<int>(*v);
  return Status::Ok();
}

Status SetInt64(int64_t* field, const std::string& value, const std::string& what) {
  StatusOr<int64_t> v = ParseInt(value, what);
  if (!v.ok()) return v.status();
  *field = *v;
  return Status::Ok();
}

Status CheckLogLevel(const std::string& level, const std::string& what) {
  static const char* kLevels[] = {"trace", "debug", "info", "warn", "error", "critical", "off"};
  for (const char* l : kLevels) {
    if (level == l) return Status::Ok();
  }
  return InvalidArgument(what + ": unknown log level '" + level +
                         "' (trace, debug, info, warn, error, critical, off)");
}

// One table for the [limits] section and the matching flags.
using LimitSetter = std::function<Status(ServerLimits*, const std::string&, const std::string&)>;
const std::map<std::string, LimitSetter>& LimitSetters() {
  static const auto* table = new std::map<std::string, LimitSetter>{
      {"max_detect_streams",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt(&l->max_detect_streams, v, w);
       }},
      {"max_watch_streams",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt(&l->max_watch_streams, v, w);
       }},
      {"queue_depth", [](ServerLimits* l, const std::string& v,
                         const std::string& w) { return SetInt(&l->queue_depth, v, w); }},
      {"max_image_width",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt(&l->max_image_width_px, v, w);
       }},
      {"max_image_height",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt(&l->max_image_height_px, v, w);
       }},
      {"max_message_bytes",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt64(&l->max_message_bytes, v, w);
       }},
      {"frame_cache_per_camera",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt(&l->frame_cache_per_camera, v, w);
       }},
      {"frame_cache_bytes",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt64(&l->frame_cache_bytes, v, w);
       }},
      {"workers", [](ServerLimits* l, const std::string& v,
                     const std::string& w) { return SetInt(&l->workers, v, w); }},
      {"watch_jpeg_quality",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt(&l->watch_jpeg_quality, v, w);
       }},
      {"max_concurrent_teach",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt(&l->max_concurrent_teach, v, w);
       }},
      {"max_queued_bytes",
       [](ServerLimits* l, const std::string& v, const std::string& w) {
         return SetInt64(&l->max_queued_bytes, v, w);
       }},
  };
  return *table;
}

bool IsEngineOption(const std::string& key) {
  for (const OptionInfo& info : DescribeOptions()) {
    if (Normalise(info.name) == key) return true;
  }
  return false;
}

Status ApplyKey(const std::string& section, const std::string& key_raw, const std::string& value,
                const std::string& where, ServerConfig* config) {
  const std::string key = Normalise(key_raw);
  if (section == "server") {
    if (key == "listen") {
      if (value.empty()) return InvalidArgument(where + ": listen is empty");
      config->listen_address = value;
    } else if (key == "db") {
      config->db_path = value;
    } else if (key == "log_level") {
      REACQ_RETURN_IF_ERROR(CheckLogLevel(value, where));
      config->log_level = value;
    } else if (key == "shutdown_grace_s") {
      StatusOr<double> v = ParseDouble(value, where);
      if (!v.ok()) return v.status();
      config->shutdown_grace_s = *v;
    } else if (key == "tls_cert") {
      config->tls.cert_file = value;
    } else if (key == "tls_key") {
      config->tls.key_file = value;
    } else if (key == "tls_client_ca") {
      config->tls.client_ca_file = value;
    } else if (key == "tls_reload_interval_s") {
      REACQ_RETURN_IF_ERROR(SetInt(&config->tls.reload_interval_s, value, where));
      if (config->tls.reload_interval_s < 1 || config->tls.reload_interval_s > 86400) {
        return InvalidArgument(where + ": tls_reload_interval_s must be in [1, 86400], got " +
                               value);
      }
    } else if (key == "auth_tokens") {
      config->auth_tokens_path = value;
    } else if (key == "metrics_listen") {
      if (!value.empty()) {
        std::string host;
        int port = 0;
        Status valid = ParseMetricsListen(value, &host, &port);
        if (!valid.ok()) return InvalidArgument(where + ": " + valid.message());
      }
      config->metrics_listen = value;
    } else if (key == "allow_insecure_network" || key == "allow_no_auth" ||
               key == "metrics_allow_network") {
      bool* flag = key == "allow_insecure_network" ? &config->allow_insecure_network
                   : key == "allow_no_auth"        ? &config->allow_no_auth
                                                   : &config->metrics_allow_network;
      if (value == "true" || value == "1" || value == "yes") {
        *flag = true;
      } else if (value == "false" || value == "0" || value == "no") {
        *flag = false;
      } else {
        return InvalidArgument(where + ": " + key + " must be true or false, got '" + value + "'");
      }
    } else {
      return InvalidArgument(where + ": unknown key '" + key_raw +
                             "' in [server] (listen, db, log_level, shutdown_grace_s, tls_cert, "
                             "tls_key, tls_client_ca, tls_reload_interval_s, auth_tokens, "
                             "allow_insecure_network, allow_no_auth, metrics_listen, "
                             "metrics_allow_network)");
    }
    return Status::Ok();
  }
  if (section == "limits") {
    auto it = LimitSetters().find(key);
    if (it == LimitSetters().end()) {
      std::string known;
      for (const auto& [name, setter] : LimitSetters()) known += (known.empty() ? "" : ", ") + name;
      return InvalidArgument(where + ": unknown key '" + key_raw + "' in [limits] (" + known + ")");
    }
    return it->second(&config->limits, value, where + ": " + key);
  }
  if (section == "engine") {
    if (key == "preset") {
      StatusOr<EngineOptions> preset = PresetOptions(value);
      if (!preset.ok()) return InvalidArgument(where + ": " + preset.status().message());
      config->preset = value;
      return Status::Ok();
    }
    if (IsRemovedOption(key)) {
      // A configuration written for an older server still starts; the option no longer exists.
      spdlog::warn("{}: engine option '{}' was removed (tried and not adopted, docs/TUNING.md); "
                   "ignored: delete the line",
                   where, key_raw);
      return Status::Ok();
    }
    if (!IsEngineOption(key)) {
      return InvalidArgument(where + ": unknown engine option '" + key_raw +
                             "' (reacq-server --list-options shows them)");
    }
    // Parse now, so that a bad value is reported with its line.
    EngineOptions scratch = EngineOptions::Defaults();
    Status s = SetOption(&scratch, key, value);
    if (!s.ok()) return InvalidArgument(where + ": " + s.message());
    config->engine_settings.emplace_back(key, value);
    return Status::Ok();
  }
  return InvalidArgument(where + ": key '" + key_raw +
                         "' outside a known section ([server], [limits], [engine])");
}

}  // namespace

Status ApplyConfigText(const std::string& text, const std::string& source, ServerConfig* config) {
  std::istringstream in(text);
  std::string line;
  std::string section;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string where = source + ":" + std::to_string(number);
    // Comments: a '#' or ';' at the start of a line, or after whitespace.
    for (size_t i = 0; i < line.size(); ++i) {
      if ((line[i] == '#' || line[i] == ';') &&
          (i == 0 || line[i - 1] == ' ' || line[i - 1] == '\t')) {
        line.resize(i);
        break;
      }
    }
    line = Trim(line);
    if (line.empty()) continue;
    if (line.front() == '[') {
      if (line.back() != ']')
        return InvalidArgument(where + ": malformed section header '" + line + "'");
      section = Trim(line.substr(1, line.size() - 2));
      if (section != "server" && section != "limits" && section != "engine") {
        return InvalidArgument(where + ": unknown section [" + section +
                               "] (known: [server], [limits], [engine])");
      }
      continue;
    }
    const size_t eq = line.find('=');
    if (eq == std::string::npos) {
      return InvalidArgument(where + ": expected 'key = value', got '" + line + "'");
    }
    const std::string key = Trim(line.substr(0, eq));
    std::string value = Trim(line.substr(eq + 1));
    if (value.size() >= 2 && value.front() == '"' && value.back() == '"') {
      value = value.substr(1, value.size() - 2);
    }
    if (key.empty()) return InvalidArgument(where + ": empty key");
    REACQ_RETURN_IF_ERROR(ApplyKey(section, key, value, where, config));
  }
  return Status::Ok();
}

Status ApplyConfigFile(const std::string& path, ServerConfig* config) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot read configuration file " + path);
  std::ostringstream text;
  text << in.rdbuf();
  return ApplyConfigText(text.str(), path, config);
}

StatusOr<EngineOptions> EngineOptionsFromConfig(const ServerConfig& config) {
  StatusOr<EngineOptions> options = PresetOptions(config.preset);
  if (!options.ok()) return options.status();
  for (const auto& [name, value] : config.engine_settings) {
    REACQ_RETURN_IF_ERROR(SetOption(&*options, name, value));
  }
  Status s = options->Check();
  if (!s.ok()) return InvalidArgument("engine options: " + s.message());
  return options;
}

std::string ResolveDatabasePath(const ServerConfig& config) {
  if (config.db_path.empty()) return DefaultDatabasePath();
  if (config.db_path.rfind("~/", 0) == 0) {
    const char* home = std::getenv("HOME");
    if (home != nullptr && home[0] != '\0') return std::string(home) + config.db_path.substr(1);
  }
  return config.db_path;
}

// The engine's settings (OptionTier::kSetting), generated from the option table: the only engine
// options a deployment is meant to change. The tuning parameters and experiments are listed by
// --list-options and documented with their figures in docs/TUNING.md.
std::string EngineSettingsHelp() {
  std::ostringstream out;
  out << "\nEngine settings ([engine] in the configuration file, or --set NAME=VALUE; default in\n"
         "brackets). The other engine options are tuning parameters chosen by measurement\n"
         "(docs/TUNING.md; reacq-server --list-options lists them all):\n";
  constexpr size_t kIndent = 32, kWidth = 100;
  for (const OptionInfo& info : DescribeOptions()) {
    if (info.tier != OptionTier::kSetting) continue;
    std::string line = "  " + info.name;
    line.resize(std::max<size_t>(line.size() + 1, kIndent), ' ');
    // The description and default, wrapped at kWidth columns under the description's start.
    std::istringstream words(info.description + " [" + info.default_value + "]");
    bool first = true;
    for (std::string word; words >> word;) {
      if (!first && line.size() + 1 + word.size() > kWidth) {
        out << line << "\n";
        line.assign(kIndent, ' ');
        first = true;
      }
      line += (first ? "" : " ") + word;
      first = false;
    }
    out << line << "\n";
  }
  return out.str();
}

std::string UsageText() {
  return R"(Usage: reacq-server [--listen HOST:PORT] [--db PATH] [--config FILE] [options]

The Reacq gRPC service (reacq.v1.Reacquisition, plus grpc.health.v1 and server reflection):
teach objects from one example, detect them in streams of frames, query them by name. Every
object lives in a SQLite database (one server) or a PostgreSQL database shared by several
servers (a fleet: what one server is taught, the others find), and is reloaded on start.

Options (flags override the configuration file, which overrides the defaults):
  --listen HOST:PORT        address to listen on (default 127.0.0.1:50051, loopback only;
                            0.0.0.0:50051 to serve the network, which needs TLS or
                            --allow-insecure-network; port 0 = any free port)
  --tls-cert FILE           serve TLS with this PEM certificate chain (with --tls-key)
  --tls-key FILE            the PEM private key of --tls-cert
  --tls-client-ca FILE      mutual TLS: clients must present a certificate this CA signed
  --tls-reload-interval S   check the TLS files for changes every S seconds (default 60);
                            replaced certificates are used without a restart
  --auth-tokens FILE        require tokens: lines "detect TOKEN" or "admin TOKEN" (Teach,
                            Rename, Delete, RegisterCamera need admin; the other reacq.v1
                            calls detect or admin; health and reflection stay open)
  --allow-insecure-network  allow a non-loopback --listen without TLS (trusted networks only)
  --allow-no-auth           allow a non-loopback --listen without --auth-tokens (trusted
                            networks only)
  --metrics-listen HOST:PORT
                            serve Prometheus metrics at http://HOST:PORT/metrics (off by
                            default; ":PORT" or "PORT" = 127.0.0.1; plain HTTP without
                            authentication: counts, timings and camera ids, no images); a
                            non-loopback HOST needs --metrics-allow-network
  --metrics-allow-network   allow a non-loopback --metrics-listen (trusted networks only)
  --db PATH                 SQLite object database (default $XDG_DATA_HOME/reacq/objects.db or
                            ~/.local/share/reacq/objects.db; created with its directory);
                            ':memory:' = no persistence;
                            postgresql://USER@HOST[:PORT]/DBNAME (or postgres://...) = a
                            PostgreSQL database shared with other servers (a libpq URI; the
                            password is best given in PGPASSWORD or ~/.pgpass). Until it is
                            reachable the server retries with backoff and grpc.health.v1 says
                            NOT_SERVING; while it is lost, Detect goes on from memory and
                            changes fail with UNAVAILABLE
  --config FILE             configuration file (see deploy/reacq-server.conf)
  --preset NAME             engine preset: default or paper
  --set NAME=VALUE          set one engine option (repeatable), e.g. --set s_min=0.85
  --list-options            list the engine options with their defaults, and exit
  --max-detect-streams N    concurrent Detect streams (default 16)
  --max-watch-streams N     concurrent Watch streams (default 16)
  --queue-depth N           frames waiting per Detect stream before the oldest is dropped (4)
  --max-image-size WxH      largest frame accepted (default 4096x4096)
  --max-message-bytes N     largest request accepted (default 71303168)
  --frame-cache N           processed frames kept per camera for Teach by reference (8)
  --workers N               threads processing frames (default 0 = one per CPU core)
  --log-level LEVEL         trace, debug (per-frame lines), info (default), warn, error, off
  --shutdown-grace S        on SIGINT/SIGTERM, let running calls finish for S seconds (5)
  --print-config            print the effective configuration as a file, and exit
  --migrate                 bring the PostgreSQL database of --db to this server's schema
                            version (create it, or apply the versioned migrations), and exit;
                            run it as the database's owner, so that the serving role needs no
                            DDL rights (deploy/README.md)
  --port-file FILE          once listening, write the port to FILE (for scripts; port 0)
  --version                 print the version, and exit
  -h, --help                this help

Examples:
  reacq-server
  reacq-server --listen 0.0.0.0:50051 --db /var/lib/reacq/objects.db \
               --tls-cert server.crt --tls-key server.key --auth-tokens tokens.txt
  reacq-server --listen 0.0.0.0:50051 --db postgresql://reacq@db.example/reacq \
               --tls-cert server.crt --tls-key server.key --auth-tokens tokens.txt
  reacq-server --config /etc/reacq/reacq-server.conf --log-level debug

Exit status: 0 ok (stopped by SIGINT/SIGTERM; --help, --version, --print-config); 1 the server
failed (the database cannot be opened, the address cannot be bound); 2 usage error (malformed
command line, a bad configuration file or value, an unsafe network setting).
)" + EngineSettingsHelp();
}

StatusOr<CommandLine> ParseCommandLine(const std::vector<std::string>& args) {
  CommandLine result;
  // The flags layer (core/common/flags.h): --flag VALUE or --flag=VALUE. The values are applied
  // with the configuration file's keys (ApplyKey), so that a flag and its key are checked alike:
  // --config first, then every other flag in the order below (repeated: the last wins; --set
  // accumulates in order).
  static const char* const kWithValue[] = {"--listen",
                                           "--db",
                                           "--config",
                                           "--preset",
                                           "--set",
                                           "--max-detect-streams",
                                           "--max-watch-streams",
                                           "--queue-depth",
                                           "--max-image-size",
                                           "--max-message-bytes",
                                           "--frame-cache",
                                           "--workers",
                                           "--log-level",
                                           "--shutdown-grace",
                                           "--tls-cert",
                                           "--tls-key",
                                           "--tls-client-ca",
                                           "--tls-reload-interval",
                                           "--auth-tokens",
                                           "--metrics-listen",
                                           "--port-file"};
  static const char* const kWithoutValue[] = {"--version",       "--print-config",
                                              "--list-options",  "--allow-insecure-network",
                                              "--allow-no-auth", "--metrics-allow-network",
                                              "--migrate"};
  flags::Parser parser("reacq-server", UsageText());
  CLI::App& app = parser.app();
  std::map<std::string, std::vector<std::string>> values;
  for (const char* name : kWithValue) {
    app.add_option(name, values[name])
        ->allow_extra_args(false)
        ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  }
  std::map<std::string, CLI::Option*> switches;
  for (const char* name : kWithoutValue) switches[name] = app.add_flag(name);
  const std::string problem = parser.ParseQuietly(args);
  if (parser.help()) {
    result.action = ServerAction::kHelp;
    return result;
  }
  if (!problem.empty()) return InvalidArgument(problem + " (reacq-server --help)");
  struct Flag {
    std::string name;
    std::string value;
  };
  std::vector<Flag> flags;
  for (const char* name : kWithValue) {
    for (const std::string& value : values[name]) flags.push_back({name, value});
  }
  for (const char* name : kWithoutValue) {
    if (switches[name]->count() > 0) flags.push_back({name, ""});
  }
  for (const Flag& f : flags) {
    if (f.name == "--config") REACQ_RETURN_IF_ERROR(ApplyConfigFile(f.value, &result.config));
  }
  ServerConfig& c = result.config;
  for (const Flag& f : flags) {
    const std::string& v = f.value;
    const std::string what = f.name;
    if (f.name == "--config") continue;
    if (f.name == "--version") {
      result.action = ServerAction::kVersion;
    } else if (f.name == "--print-config") {
      result.action = ServerAction::kPrintConfig;
    } else if (f.name == "--list-options") {
      result.action = ServerAction::kListOptions;
    } else if (f.name == "--migrate") {
      result.action = ServerAction::kMigrate;
    } else if (f.name == "--listen") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "listen", v, what, &c));
    } else if (f.name == "--db") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "db", v, what, &c));
    } else if (f.name == "--log-level") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "log_level", v, what, &c));
    } else if (f.name == "--shutdown-grace") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "shutdown_grace_s", v, what, &c));
    } else if (f.name == "--tls-cert") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "tls_cert", v, what, &c));
    } else if (f.name == "--tls-key") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "tls_key", v, what, &c));
    } else if (f.name == "--tls-client-ca") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "tls_client_ca", v, what, &c));
    } else if (f.name == "--tls-reload-interval") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "tls_reload_interval_s", v, what, &c));
    } else if (f.name == "--auth-tokens") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "auth_tokens", v, what, &c));
    } else if (f.name == "--metrics-listen") {
      REACQ_RETURN_IF_ERROR(ApplyKey("server", "metrics_listen", v, what, &c));
    } else if (f.name == "--port-file") {
      if (v.empty()) return InvalidArgument("--port-file needs a file name");
      result.port_file = v;
    } else if (f.name == "--allow-insecure-network") {
      c.allow_insecure_network = true;
    } else if (f.name == "--allow-no-auth") {
      c.allow_no_auth = true;
    } else if (f.name == "--metrics-allow-network") {
      c.metrics_allow_network = true;
    } else if (f.name == "--preset") {
      REACQ_RETURN_IF_ERROR(ApplyKey("engine", "preset", v, what, &c));
    } else if (f.name == "--set") {
      const size_t eq = v.find('=');
      if (eq == std::string::npos || eq == 0) {
        return InvalidArgument("--set expects NAME=VALUE, got '" + v + "'");
      }
      REACQ_RETURN_IF_ERROR(
          ApplyKey("engine", Trim(v.substr(0, eq)), Trim(v.substr(eq + 1)), what, &c));
    } else if (f.name == "--max-detect-streams") {
      REACQ_RETURN_IF_ERROR(ApplyKey("limits", "max_detect_streams", v, what, &c));
    } else if (f.name == "--max-watch-streams") {
      REACQ_RETURN_IF_ERROR(ApplyKey("limits", "max_watch_streams", v, what, &c));
    } else if (f.name == "--queue-depth") {
      REACQ_RETURN_IF_ERROR(ApplyKey("limits", "queue_depth", v, what, &c));
    } else if (f.name == "--max-message-bytes") {
      REACQ_RETURN_IF_ERROR(ApplyKey("limits", "max_message_bytes", v, what, &c));
    } else if (f.name == "--frame-cache") {
      REACQ_RETURN_IF_ERROR(ApplyKey("limits", "frame_cache_per_camera", v, what, &c));
    } else if (f.name == "--workers") {
      REACQ_RETURN_IF_ERROR(ApplyKey("limits", "workers", v, what, &c));
    } else if (f.name == "--max-image-size") {
      const size_t x = v.find('x');
      if (x == std::string::npos) {
        return InvalidArgument("--max-image-size expects WIDTHxHEIGHT, got '" + v + "'");
      }
      REACQ_RETURN_IF_ERROR(ApplyKey("limits", "max_image_width", v.substr(0, x), what, &c));
      REACQ_RETURN_IF_ERROR(ApplyKey("limits", "max_image_height", v.substr(x + 1), what, &c));
    }
  }
  return result;
}

std::string ConfigToText(const ServerConfig& config, const EngineOptions& engine) {
  const ServerLimits& l = config.limits;
  std::ostringstream out;
  out << "# reacq-server configuration (effective values)\n"
      << "[server]\n"
      << "listen = " << config.listen_address << "\n"
      << "db = "
      << (IsPostgresUri(config.db_path) ? RedactPostgresUri(config.db_path)
                                        : ResolveDatabasePath(config))
      << "\n"
      << "log_level = " << config.log_level << "\n"
      << "shutdown_grace_s = " << config.shutdown_grace_s << "\n"
      << (config.tls.cert_file.empty() ? "# " : "") << "tls_cert = " << config.tls.cert_file << "\n"
      << (config.tls.key_file.empty() ? "# " : "") << "tls_key = " << config.tls.key_file << "\n"
      << (config.tls.client_ca_file.empty() ? "# " : "")
      << "tls_client_ca = " << config.tls.client_ca_file << "\n"
      << "tls_reload_interval_s = " << config.tls.reload_interval_s << "\n"
      << (config.auth_tokens_path.empty() ? "# " : "")
      << "auth_tokens = " << config.auth_tokens_path << "\n"
      << "allow_insecure_network = " << (config.allow_insecure_network ? "true" : "false") << "\n"
      << "allow_no_auth = " << (config.allow_no_auth ? "true" : "false") << "\n"
      << (config.metrics_listen.empty() ? "# " : "") << "metrics_listen = " << config.metrics_listen
      << "\n"
      << "metrics_allow_network = " << (config.metrics_allow_network ? "true" : "false") << "\n\n"
      << "[limits]\n"
      << "max_detect_streams = " << l.max_detect_streams << "\n"
      << "max_watch_streams = " << l.max_watch_streams << "\n"
      << "queue_depth = " << l.queue_depth << "\n"
      << "max_image_width = " << l.max_image_width_px << "\n"
      << "max_image_height = " << l.max_image_height_px << "\n"
      << "max_message_bytes = " << l.max_message_bytes << "\n"
      << "frame_cache_per_camera = " << l.frame_cache_per_camera << "\n"
      << "frame_cache_bytes = " << l.frame_cache_bytes << "\n"
      << "workers = " << l.workers << "\n"
      << "watch_jpeg_quality = " << l.watch_jpeg_quality << "\n"
      << "max_concurrent_teach = " << l.max_concurrent_teach << "\n"
      << "max_queued_bytes = " << l.max_queued_bytes << "\n\n"
      << "[engine]\n"
      << "preset = " << config.preset << "\n";
  // The settings first, then the tuning parameters and the experiments, each group headed.
  for (const OptionTier tier : {OptionTier::kSetting, OptionTier::kTuning, OptionTier::kExperiment}) {
    out << "\n# --- " << TierName(tier) << "s"
        << (tier == OptionTier::kSetting ? " (what a deployment may change)"
            : tier == OptionTier::kTuning ? " (chosen by measurement: docs/TUNING.md)"
                                          : " (alternatives under measurement)")
        << "\n";
    for (const OptionInfo& info : DescribeOptions()) {
      if (info.tier != tier) continue;
      StatusOr<std::string> value = GetOption(engine, info.name);
      out << "# " << info.description << "\n"
          << info.name << " = " << (value.ok() ? *value : "?") << "\n";
    }
  }
  return out.str();
}

}  // namespace reacq::server
