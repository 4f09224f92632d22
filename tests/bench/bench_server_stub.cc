// Built when the server library is not part of this build: the server figures are unavailable.
#include <iostream>

#include "tests/bench/bench_server.h"
#include "tests/bench/bench_soak.h"
#include "tests/bench/bench_store.h"

namespace reacq::bench {

bool ServerBenchAvailable() { return false; }

StatusOr<ServerBenchResult> RunServerBench(const EngineOptions&, ObjectStore*,
                                           const std::vector<std::string>&, int, int, int,
                                           const BenchTls&) {
  return Unavailable("reacq-bench was built without the server library");
}

StatusOr<std::unique_ptr<ObjectStore>> OpenSqliteStore(const std::string&) {
  return Unavailable("reacq-bench was built without the server's SQLite store");
}

StatusOr<std::unique_ptr<ObjectStore>> OpenPostgresStore(const std::string&) {
  return Unavailable("reacq-bench was built without the server's PostgreSQL store");
}

bool WantsSoak(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--soak") return true;
  }
  return false;
}

int SoakMain(int, char**) {
  std::cerr << "reacq-bench --soak: this build has no server library\n";
  return 1;
}

bool WantsStoreFps(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--store-fps") return true;
  }
  return false;
}

int StoreFpsMain(int, char**) {
  std::cerr << "reacq-bench --store-fps: this build has no server library\n";
  return 1;
}

}  // namespace reacq::bench
