#include "server/config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include "tests/server/test_util.h"

namespace reacq::server {
namespace {

using ::testing::HasSubstr;

TEST(ConfigText, AppliesEverySection) {
  ServerConfig config;
  const std::string text = R"(
# a comment
[server]
listen = 0.0.0.0:6000   # trailing comment
db = "/var/lib/reacq/objects.db"
log_level = debug
shutdown_grace_s = 2.5

[limits]
max_detect_streams = 3
queue-depth = 7
max_image_width = 2000
max_image_height = 1000
frame_cache_per_camera = 2
workers = 1

[engine]
preset = paper
s_min = 0.85
min-frame-gap = 2
)";
  ASSERT_TRUE(ApplyConfigText(text, "test.conf", &config).ok());
  EXPECT_EQ(config.listen_address, "0.0.0.0:6000");
  EXPECT_EQ(config.db_path, "/var/lib/reacq/objects.db");
  EXPECT_EQ(config.log_level, "debug");
  EXPECT_EQ(config.shutdown_grace_s, 2.5);
  EXPECT_EQ(config.limits.max_detect_streams, 3);
  EXPECT_EQ(config.limits.queue_depth, 7);
  EXPECT_EQ(config.limits.max_image_width_px, 2000);
  EXPECT_EQ(config.limits.max_image_height_px, 1000);
  EXPECT_EQ(config.limits.frame_cache_per_camera, 2);
  EXPECT_EQ(config.limits.workers, 1);
  EXPECT_EQ(config.preset, "paper");
  auto engine = EngineOptionsFromConfig(config);
  ASSERT_TRUE(engine.ok()) << engine.status().ToString();
  EXPECT_EQ(engine->matching.min_similarity, 0.85);
  EXPECT_EQ(engine->augmentation.min_frame_gap, 2);
  EXPECT_EQ(*GetOption(*engine, "s_min"), *GetOption(*engine, "s-min"));
}

// A configuration written for an older server, naming an option since removed (issue 29), still
// starts: the line is ignored with a warning; the option is not applied.
TEST(ConfigText, ARemovedEngineOptionIsIgnored) {
  ServerConfig config;
  ASSERT_TRUE(ApplyConfigText("[engine]\ntrack_min_guided_support = 3\ns_min = 0.85\n"
                              "guided-augment-max-anisotropy = 1.25\n",
                              "old.conf", &config)
                  .ok());
  ASSERT_EQ(config.engine_settings.size(), 1u);
  EXPECT_EQ(config.engine_settings[0].first, "s_min");
  StatusOr<EngineOptions> engine = EngineOptionsFromConfig(config);
  ASSERT_TRUE(engine.ok()) << engine.status().ToString();
  EXPECT_EQ(*GetOption(*engine, "s_min"), "0.85");
  // A name that never existed is still refused.
  EXPECT_FALSE(ApplyConfigText("[engine]\ntrack_min_guided_supports = 3\n", "x.conf", &config).ok());
}

TEST(ConfigText, ErrorsNameTheSourceAndLine) {
  ServerConfig config;
  auto error = [&](const std::string& text) { return ApplyConfigText(text, "x.conf", &config); };
  Status unknown_key = error("[server]\nlisten = a:1\nport = 5\n");
  EXPECT_EQ(unknown_key.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(unknown_key.message(), HasSubstr("x.conf:3: unknown key 'port' in [server]"));
  EXPECT_THAT(error("[engine]\nno_such_option = 1\n").message(),
              HasSubstr("x.conf:2: unknown engine option 'no_such_option'"));
  EXPECT_THAT(error("[engine]\ns_min = lots\n").message(), HasSubstr("x.conf:2"));
  EXPECT_THAT(error("[limits]\nqueue_depth = 2.5\n").message(),
              HasSubstr("x.conf:2: queue_depth: '2.5' is not an integer"));
  EXPECT_THAT(error("[network]\n").message(), HasSubstr("x.conf:1: unknown section [network]"));
  EXPECT_THAT(error("listen = a:1\n").message(), HasSubstr("outside a known section"));
  EXPECT_THAT(error("[server]\njust words\n").message(), HasSubstr("expected 'key = value'"));
  EXPECT_THAT(error("[server]\nlog_level = loud\n").message(), HasSubstr("unknown log level"));
  EXPECT_THAT(error("[engine]\npreset = fastest\n").message(), HasSubstr("x.conf:2"));
}

TEST(ConfigText, OutOfRangeEngineValuesFailInCheck) {
  ServerConfig config;
  ASSERT_TRUE(ApplyConfigText("[engine]\ns_min = 7\n", "x.conf", &config).ok());
  auto engine = EngineOptionsFromConfig(config);
  ASSERT_FALSE(engine.ok());
  EXPECT_EQ(engine.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(engine.status().message(), HasSubstr("engine options"));
}

TEST(CommandLine, FlagsOverrideTheFileWhereverItAppears) {
  testing::TempDir dir;
  const std::string file = dir.File("server.conf");
  std::ofstream(file) << "[server]\nlisten = 10.0.0.1:7000\ndb = /from/file.db\n"
                         "[limits]\nqueue_depth = 9\n[engine]\ns_min = 0.8\n";
  auto parsed = ParseCommandLine({"--db", "/from/flag.db", "--config", file, "--queue-depth=3",
                                  "--set", "s_min=0.95", "--max-image-size", "640x480"});
  ASSERT_TRUE(parsed.ok()) << parsed.status().ToString();
  EXPECT_EQ(parsed->action, ServerAction::kRun);
  const ServerConfig& c = parsed->config;
  EXPECT_EQ(c.listen_address, "10.0.0.1:7000");  // from the file
  EXPECT_EQ(c.db_path, "/from/flag.db");         // the flag wins, though it came first
  EXPECT_EQ(c.limits.queue_depth, 3);
  EXPECT_EQ(c.limits.max_image_width_px, 640);
  EXPECT_EQ(c.limits.max_image_height_px, 480);
  auto engine = EngineOptionsFromConfig(c);
  ASSERT_TRUE(engine.ok());
  EXPECT_EQ(engine->matching.min_similarity, 0.95);  // the --set after the file's value
}

TEST(CommandLine, DefaultsActionsAndErrors) {
  auto defaults = ParseCommandLine({});
  ASSERT_TRUE(defaults.ok());
  EXPECT_EQ(defaults->config.listen_address, "127.0.0.1:50051");
  EXPECT_EQ(defaults->config.db_path, "");
  EXPECT_EQ(defaults->config.preset, "default");
  EXPECT_EQ(ParseCommandLine({"--help"})->action, ServerAction::kHelp);
  EXPECT_EQ(ParseCommandLine({"--version"})->action, ServerAction::kVersion);
  EXPECT_EQ(ParseCommandLine({"--print-config"})->action, ServerAction::kPrintConfig);
  EXPECT_EQ(ParseCommandLine({"--migrate", "--db", "postgresql://u@h/d"})->action,
            ServerAction::kMigrate);
  EXPECT_EQ(ParseCommandLine({"--list-options"})->action, ServerAction::kListOptions);
  EXPECT_THAT(ParseCommandLine({"--bogus"}).status().message(), HasSubstr("unknown argument"));
  EXPECT_THAT(ParseCommandLine({"--listen"}).status().message(), HasSubstr("needs a value"));
  EXPECT_THAT(ParseCommandLine({"--set", "s_min"}).status().message(), HasSubstr("NAME=VALUE"));
  EXPECT_THAT(ParseCommandLine({"--max-image-size", "big"}).status().message(),
              HasSubstr("WIDTHxHEIGHT"));
  EXPECT_EQ(ParseCommandLine({"--config", "/no/such/file.conf"}).status().code(),
            StatusCode::kNotFound);
  EXPECT_THAT(UsageText(), HasSubstr("--listen HOST:PORT"));
}

TEST(CommandLine, PrintedConfigReadsBackTheSame) {
  auto parsed = ParseCommandLine(
      {"--preset", "paper", "--set", "t_d=7", "--queue-depth", "5", "--db", "/tmp/x.db"});
  ASSERT_TRUE(parsed.ok());
  auto engine = EngineOptionsFromConfig(parsed->config);
  ASSERT_TRUE(engine.ok());
  const std::string text = ConfigToText(parsed->config, *engine);
  ServerConfig again;
  ASSERT_TRUE(ApplyConfigText(text, "printed", &again).ok());
  auto engine_again = EngineOptionsFromConfig(again);
  ASSERT_TRUE(engine_again.ok());
  for (const OptionInfo& info : DescribeOptions()) {
    EXPECT_EQ(*GetOption(*engine, info.name), *GetOption(*engine_again, info.name)) << info.name;
  }
  EXPECT_EQ(again.limits.queue_depth, 5);
  EXPECT_EQ(again.db_path, "/tmp/x.db");
}

TEST(ServerLimits, CheckNamesTheLimit) {
  ServerLimits limits;
  EXPECT_TRUE(limits.Check().ok());
  limits.queue_depth = 0;
  EXPECT_THAT(limits.Check().message(), HasSubstr("queue_depth=0"));
  limits = ServerLimits();
  limits.watch_jpeg_quality = 101;
  EXPECT_THAT(limits.Check().message(), HasSubstr("watch_jpeg_quality"));
}

TEST(ResolveDatabasePath, ExpandsHome) {
  const char* home = std::getenv("HOME");
  ServerConfig config;
  config.db_path = "~/reacq.db";
  if (home != nullptr && home[0] != '\0') {
    EXPECT_EQ(ResolveDatabasePath(config), std::string(home) + "/reacq.db");
  }
  config.db_path = "/abs.db";
  EXPECT_EQ(ResolveDatabasePath(config), "/abs.db");
}

}  // namespace
}  // namespace reacq::server
