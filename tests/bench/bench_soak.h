// reacq-bench --soak MINUTES: sustained load through a real reacq-server process (bench_soak.cc).
#pragma once

namespace reacq::bench {

// Whether the command line asks for the soak (--soak anywhere).
bool WantsSoak(int argc, char** argv);
// The soak: its own flags (reacq-bench --soak 1 --help), exit code 0 = passed.
int SoakMain(int argc, char** argv);

}  // namespace reacq::bench
