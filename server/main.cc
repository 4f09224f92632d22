// reacq-server: see `reacq-server --help` and deploy/reacq-server.conf.
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "core/common/allocator.h"
#include "core/store/object_store.h"
#include "server/config.h"
#include "server/server.h"
#include "server/store/postgres_object_store.h"
#include "server/store/sqlite_object_store.h"
#include "server/store_sync.h"

namespace {

using reacq::server::ServerAction;

void SetUpLogging(const std::string& level) {
  auto logger = spdlog::stderr_color_mt("reacq");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e%z %^%l%$ %v");
  spdlog::set_level(spdlog::level::from_str(level));
  spdlog::flush_on(spdlog::level::info);
}

void PrintOptions() {
  // Settings first (what a deployment may change), then tuning parameters, then experiments.
  std::printf("%-32s %-10s %-12s %s\n", "NAME", "TIER", "DEFAULT", "DESCRIPTION");
  for (const reacq::OptionTier tier : {reacq::OptionTier::kSetting, reacq::OptionTier::kTuning,
                                       reacq::OptionTier::kExperiment}) {
    for (const reacq::OptionInfo& info : reacq::DescribeOptions()) {
      if (info.tier != tier) continue;
      std::printf("%-32s %-10s %-12s %s\n", info.name.c_str(), reacq::TierName(info.tier),
                  info.default_value.c_str(), info.description.c_str());
    }
  }
}

int Run(const reacq::server::CommandLine& command_line, const sigset_t& signals,
        const std::string& port_file) {
  const reacq::server::ServerConfig& config = command_line.config;
  reacq::StatusOr<reacq::EngineOptions> engine = reacq::server::EngineOptionsFromConfig(config);
  if (!engine.ok()) {
    std::fprintf(stderr, "reacq-server: %s\n", engine.status().message().c_str());
    return 2;
  }
  reacq::Status limits = config.limits.Check();
  if (!limits.ok()) {
    std::fprintf(stderr, "reacq-server: %s\n", limits.message().c_str());
    return 2;
  }
  SetUpLogging(config.log_level);

  reacq::server::ServerOptions options;
  options.listen_address = config.listen_address;
  options.engine = *engine;
  options.limits = config.limits;
  options.shutdown_grace_s = config.shutdown_grace_s;
  options.tls = config.tls;
  options.allow_insecure_network = config.allow_insecure_network;
  options.allow_no_auth = config.allow_no_auth;
  options.metrics_allow_network = config.metrics_allow_network;
  options.metrics_listen = config.metrics_listen;
  if (!config.auth_tokens_path.empty()) {
    auto tokens = reacq::server::TokenTable::Load(config.auth_tokens_path);
    if (!tokens.ok()) {
      spdlog::critical("cannot use --auth-tokens: {}", tokens.status().message());
      return 2;
    }
    options.tokens = std::make_shared<const reacq::server::TokenTable>(std::move(*tokens));
  }
  reacq::Status security = reacq::server::CheckSecurity(options);
  if (!security.ok()) {
    spdlog::critical("{}", security.message());
    return 2;
  }

  std::unique_ptr<reacq::ObjectStore> store;
  reacq::PostgresObjectStore* postgres = nullptr;
  std::string store_description;
  std::unique_ptr<reacq::server::StartingUpServer> starting;
  reacq::StatusOr<std::unique_ptr<reacq::server::ReacqServer>> server =
      reacq::Internal("not started");
  if (reacq::IsPostgresUri(config.db_path)) {
    // PostgreSQL may be down (or not up yet): retry with backoff, saying NOT_SERVING meanwhile.
    reacq::PostgresStoreOptions pg_options;
    pg_options.max_views = engine->augmentation.max_views;
    store_description = "postgresql:" + reacq::RedactPostgresUri(config.db_path);
    double backoff_s = 0.25;
    for (int attempt = 1;; ++attempt) {
      reacq::Status failure;
      auto pg = reacq::PostgresObjectStore::Open(config.db_path, pg_options);
      if (pg.ok()) {
        postgres = pg->get();
        store = std::move(*pg);
        options.store_description = store_description;
        if (starting) {
          options.listen_address =
              config.listen_address.substr(0, config.listen_address.rfind(':')) + ":" +
              std::to_string(starting->port());
        }
        server = reacq::server::ReacqServer::Start(options, store.get());
        if (server.ok()) break;
        failure = server.status();
        store.reset();
        postgres = nullptr;
      } else {
        failure = pg.status();
      }
      if (failure.code() != reacq::StatusCode::kUnavailable) {
        spdlog::critical("cannot start on {}: {}", store_description, failure.ToString());
        return 1;
      }
      if (!starting) {
        auto placeholder =
            reacq::server::StartingUpServer::Start(config.listen_address, config.tls);
        if (!placeholder.ok()) {
          spdlog::critical("cannot start: {}", placeholder.status().ToString());
          return 1;
        }
        starting = std::move(*placeholder);
        if (!port_file.empty()) {
          std::ofstream out(port_file + ".tmp");
          out << starting->port() << "\n";
          out.close();
          std::rename((port_file + ".tmp").c_str(), port_file.c_str());
        }
      }
      spdlog::warn("store: attempt {}: {}; health NOT_SERVING, retrying in {:.2f} s", attempt,
                   failure.ToString(), backoff_s);
      const timespec wait{
          static_cast<time_t>(backoff_s),
          static_cast<long>((backoff_s - static_cast<double>(static_cast<time_t>(backoff_s))) *
                            1e9)};
      if (sigtimedwait(&signals, nullptr, &wait) > 0) {
        spdlog::info("signal while waiting for the database: stopping");
        return 0;
      }
      backoff_s = std::min(backoff_s * 2, 5.0);
    }
    starting.reset();  // the real server holds the port now
    reacq::Reacquirer* running = (*server)->engine();
    postgres->StartFollowing(
        [running](const reacq::StoreChange& change) {
          reacq::server::ApplyStoreChange(running, change);
        },
        nullptr, postgres->loaded_seq(),
        [running](std::vector<reacq::Object> objects) {
          reacq::server::ReloadFromStore(running, std::move(objects));
        });
  } else {
    if (config.db_path == reacq::server::kInMemoryDatabase) {
      store = std::make_unique<reacq::MemoryObjectStore>();
      store_description = "memory (not persistent)";
      spdlog::warn("store: in memory only; objects are lost when the server stops");
    } else {
      const std::string path = reacq::server::ResolveDatabasePath(config);
      auto sqlite = reacq::SqliteObjectStore::Open(path);
      if (!sqlite.ok()) {
        spdlog::critical("cannot open the object database: {}", sqlite.status().ToString());
        return 1;
      }
      store_description = "sqlite:" + path;
      store = std::move(*sqlite);
    }
    options.store_description = store_description;
    server = reacq::server::ReacqServer::Start(options, store.get());
    if (!server.ok()) {
      spdlog::critical("cannot start: {}", server.status().ToString());
      return 1;
    }
  }
  if (!port_file.empty()) {
    std::ofstream out(port_file + ".tmp");
    out << (*server)->port() << "\n";
    out.close();
    std::rename((port_file + ".tmp").c_str(), port_file.c_str());
  }

  // SIGINT/SIGTERM/SIGHUP are blocked in every thread; this one waits for them. SIGHUP reloads
  // the token file (a bad file is logged and the old tokens stay); the TLS files reload by
  // themselves.
  std::thread signal_thread([&] {
    while (true) {
      int signal_number = 0;
      sigwait(&signals, &signal_number);
      if (signal_number == SIGHUP) {
        if (config.auth_tokens_path.empty()) {
          spdlog::info("signal: SIGHUP (no --auth-tokens to reload)");
          continue;
        }
        auto tokens = reacq::server::TokenTable::Load(config.auth_tokens_path);
        if (!tokens.ok()) {
          spdlog::error("signal: SIGHUP: the token file is not reloaded, the old tokens stay: {}",
                        tokens.status().message());
          continue;
        }
        reacq::Status replaced = (*server)->ReplaceTokens(
            std::make_shared<const reacq::server::TokenTable>(std::move(*tokens)));
        if (!replaced.ok()) spdlog::error("signal: SIGHUP: {}", replaced.message());
        continue;
      }
      spdlog::info("signal: {}", signal_number == SIGINT ? "SIGINT" : "SIGTERM");
      (*server)->Shutdown();
      return;
    }
  });
  (*server)->Wait();
  signal_thread.join();
  if (postgres) postgres->StopFollowing();  // it applies changes to the engine
  server->reset();                          // before the store it writes through
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  reacq::ConfigureAllocatorForFrames();
  // Before any thread exists, so that all inherit the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  std::vector<std::string> args(argv + 1, argv + argc);
  auto command_line = reacq::server::ParseCommandLine(args);
  if (!command_line.ok()) {
    std::fprintf(stderr, "reacq-server: %s\n", command_line.status().message().c_str());
    return 2;
  }
  switch (command_line->action) {
    case ServerAction::kHelp:
      std::fputs(reacq::server::UsageText().c_str(), stdout);
      return 0;
    case ServerAction::kVersion:
      std::printf("reacq-server %s (API reacq.v1, database schema %d)\n",
                  reacq::server::ServerVersion(), reacq::SqliteObjectStore::kSchemaVersion);
      return 0;
    case ServerAction::kListOptions:
      PrintOptions();
      return 0;
    case ServerAction::kPrintConfig: {
      auto engine = reacq::server::EngineOptionsFromConfig(command_line->config);
      if (!engine.ok()) {
        std::fprintf(stderr, "reacq-server: %s\n", engine.status().message().c_str());
        return 2;
      }
      std::fputs(reacq::server::ConfigToText(command_line->config, *engine).c_str(), stdout);
      return 0;
    }
    case ServerAction::kMigrate: {
      const std::string& db = command_line->config.db_path;
      if (!reacq::IsPostgresUri(db)) {
        std::fprintf(stderr,
                     "reacq-server: --migrate needs --db postgresql://... (a SQLite database "
                     "is created and checked by the server itself)\n");
        return 2;
      }
      auto migrated = reacq::PostgresObjectStore::Migrate(db);
      if (!migrated.ok()) {
        std::fprintf(stderr, "reacq-server: --migrate: %s\n",
                     migrated.status().ToString().c_str());
        return 1;
      }
      if (migrated->from == migrated->to) {
        std::printf("migrate: %s is at schema version %d already; nothing to do\n",
                    reacq::RedactPostgresUri(db).c_str(), migrated->to);
      } else {
        std::printf("migrate: %s brought from schema version %d to %d\n",
                    reacq::RedactPostgresUri(db).c_str(), migrated->from, migrated->to);
      }
      return 0;
    }
    case ServerAction::kRun:
      break;
  }
  return Run(*command_line, signals, command_line->port_file);
}
