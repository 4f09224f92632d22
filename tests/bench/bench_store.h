// reacq-bench --store-fps: Detect throughput with each object store in the path (bench_store.cc).
#pragma once

namespace reacq::bench {

// Whether the command line asks for it (--store-fps anywhere).
bool WantsStoreFps(int argc, char** argv);
// Its own flags (reacq-bench --store-fps --help); exit code 0 = measured (or skipped).
int StoreFpsMain(int argc, char** argv);

}  // namespace reacq::bench
