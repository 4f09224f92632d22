// libFuzzer harness: the server's configuration file parser (server/config.h), then the engine
// options it yields (validated by EngineOptions::Check).
#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "server/config.h"

using namespace reacq;
using namespace reacq::server;

// spdlog logs refusals: quiet for speed.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  spdlog::set_level(spdlog::level::off);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  ServerConfig config;
  if (!ApplyConfigText(text, "fuzz.conf", &config).ok()) return 0;
  StatusOr<EngineOptions> engine = EngineOptionsFromConfig(config);
  if (engine.ok()) (void)ConfigToText(config, *engine);
  return 0;
}
