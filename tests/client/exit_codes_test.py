#!/usr/bin/env python3
"""Every program exits 0 ok, 1 failed, 2 usage (reacq-plan 3 not grounded, reacq-eval 3 a
threshold missed), and says so in its --help (client/common/status.h; the server, reacq-eval and
reacq-bench parse through the same flags layer, core/common/flags.h).
  usage: exit_codes_test.py BUILD_DIR SOURCE_DIR
"""
import re
import socket
import subprocess
import sys

BUILD, SOURCE = sys.argv[1], sys.argv[2]
PROGRAMS = {
    "reacqctl": f"{BUILD}/client/cli/reacqctl",
    "reacq-stream": f"{BUILD}/client/stream/reacq-stream",
    "reacq-plan": f"{BUILD}/client/planner/reacq-plan",
    "reacq-tablet": f"{BUILD}/client/tablet/reacq-tablet",
    "reacq-server": f"{BUILD}/server/reacq-server",
    "reacq-eval": f"{BUILD}/tests/eval/reacq-eval",
    "reacq-bench": f"{BUILD}/tests/bench/reacq-bench",
}
failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


def run(args):
    return subprocess.run(args, capture_output=True, text=True, timeout=60)


# A loopback port nobody listens on (bound, then closed).
s = socket.socket()
s.bind(("127.0.0.1", 0))
dead = f"127.0.0.1:{s.getsockname()[1]}"
s.close()

for name, path in PROGRAMS.items():
    h = run([path, "--help"])
    check(h.returncode == 0, f"{name} --help exits 0")
    text = " ".join(h.stdout.split())
    check(re.search(r"Exit status: 0 ok( \([^)]*\))?; 1", text) is not None and
          "2 usage error" in text,
          f"{name} --help documents the exit codes")
    r = run([path, "--no-such-flag"])
    check(r.returncode == 2, f"{name} --no-such-flag exits 2 (got {r.returncode})")
    check(f"{name}: " in r.stderr, f"{name}: the usage error names the program: {r.stderr!r}")

check("3 not grounded" in " ".join(run([PROGRAMS["reacq-plan"], "--help"]).stdout.split()),
      "reacq-plan --help documents 3")
r = run([PROGRAMS["reacqctl"], "--server", dead, "--timeout", "5", "list"])
check(r.returncode == 1 and "cannot reach reacq-server at " + dead in r.stderr,
      f"reacqctl, no server: exit 1, says so ({r.returncode}, {r.stderr.strip()!r})")
r = run([PROGRAMS["reacq-plan"], "--server", dead, "--timeout", "5", "go to the box"])
check(r.returncode == 1 and "cannot reach reacq-server at " + dead in r.stderr,
      f"reacq-plan, no server: exit 1, says so ({r.returncode}, {r.stderr.strip()!r})")
r = run([PROGRAMS["reacq-stream"], "--server", dead, "--timeout", "2",
         f"{SOURCE}/samples/box.png"])
check(r.returncode == 1, f"reacq-stream, no server: exit 1 ({r.returncode})")

# The flags layer (core/common/flags.h): --flag=VALUE works for every flag of every program.
r = run([PROGRAMS["reacqctl"], f"--server={dead}", "--timeout=5", "--json", "list"])
check(r.returncode == 1 and dead in r.stderr, f"reacqctl --server=ADDR --timeout=S ({r.stderr!r})")
r = run([PROGRAMS["reacq-plan"], f"--server={dead}", "--timeout=5", "--camera=front",
         "--camera", "back", "go", "to", "the", "box"])
check(r.returncode == 1 and dead in r.stderr, f"reacq-plan --server=ADDR --camera=ID ({r.stderr!r})")
r = run([PROGRAMS["reacq-stream"], f"--server={dead}", "--timeout=1", "--camera-id=front",
         f"{SOURCE}/samples/box.png"])
check(r.returncode == 1 and dead in r.stderr, f"reacq-stream --server=ADDR ({r.stderr!r})")
r = run([PROGRAMS["reacq-tablet"], "--listen=127.0.0.1:99999"])
check(r.returncode == 2 and "0..65535" in r.stderr, f"reacq-tablet --listen=BAD ({r.stderr!r})")
for name, args in (("reacq-stream", ["--fps=x", "a.png"]), ("reacq-plan", ["--wait=-1", "x"]),
                   ("reacqctl", ["--timeout=0", "list"]), ("reacq-tablet", ["--timeout=nan"])):
    r = run([PROGRAMS[name], *args])
    check(r.returncode == 2 and args[0].split("=")[0] + ":" in r.stderr,
          f"{name} {args[0]}: exit 2 naming the flag ({r.stderr.strip()!r})")

# reacq-eval and reacq-bench (measurement programs) answer bad values like the others: exit 2,
# "PROGRAM: the flag and what is wrong (PROGRAM --help)".
for name, args, needle in (
        ("reacq-eval", ["--jobs=0", "seq"], "--jobs"),
        ("reacq-eval", ["--stride", "1,x", "seq"], "--stride"),
        ("reacq-eval", ["--s_mni", "0.8", "seq"], "did you mean --s_min"),
        ("reacq-bench", ["--repeats=0"], "--repeats"),
        ("reacq-bench", ["--sizes", "10y10"], "--sizes"),
        ("reacq-bench", ["--soak", "1", "--soak-hz=0"], "--soak-hz"),
        ("reacq-bench", ["--soak"], "--soak needs a value")):
    r = run([PROGRAMS[name], *args])
    hint = f"({name} --soak --help)" if "--soak" in args else f"({name} --help)"
    check(r.returncode == 2 and needle in r.stderr and hint in r.stderr,
          f"{name} {' '.join(args)}: exit 2 naming the flag ({r.stderr.strip()!r})")
h = run([PROGRAMS["reacq-bench"], "--soak", "1", "--help"])
check(h.returncode == 0 and "2 usage" in " ".join(h.stdout.split()),
      "reacq-bench --soak 1 --help: the soak's help with the exit codes")

if failures:
    sys.exit(f"{len(failures)} check(s) failed: {failures}")
print("exit_codes_test: all checks passed")
