#!/usr/bin/env bash
# The README's test command: installs what is needed (Debian 12 packages, and Chromium + Node for
# the tablet's browser test), builds everything warning-free, and runs every test with ctest:
# unit tests, server tests through a real stub, end-to-end tests with the real binaries, the
# evaluation on a small real subset (label `eval`), the planner corpus, the browser test, the
# 1-minute soak (label `soak`), the fleet in containers with podman (label `container`), and, in
# builds of their own, the server's stream and watch tests under TSan and a short run of every
# fuzz harness (label `fuzz`); see the end.
#   scripts/test.sh [ctest args...]      e.g. scripts/test.sh -L unit
set -euo pipefail
cd "$(dirname "$0")/.."

# Chromium and Node only when the browser test can be among those run, podman and its tools only
# when the container test can (label `container`): not for a run restricted to labels without
# them (e.g. -L unit, -L server), nor for one excluding them.
want_browser=1
want_containers=1
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
  case "${args[i]}" in
    -L | --label-regex) label="${args[i + 1]:-}" ;;
    -L?* ) label="${args[i]#-L}" ;;
    --label-regex=*) label="${args[i]#--label-regex=}" ;;
    -LE | --label-exclude) exclude="${args[i + 1]:-}"
      if [[ "browser" =~ $exclude ]]; then want_browser=0; fi
      if [[ "container" =~ $exclude ]]; then want_containers=0; fi
      continue ;;
    *) continue ;;
  esac
  if ! [[ "browser" =~ $label ]]; then want_browser=0; fi
  if ! [[ "container" =~ $label ]]; then want_containers=0; fi
done
deps_args=()
if ((want_browser)); then deps_args+=(--browser); fi
if ((want_containers)); then deps_args+=(--containers); fi
scripts/install-deps.sh "${deps_args[@]}"
# The container test (tests/container/fleet_container_test.sh, ctest label `container`) builds
# the image from this build's install tree and brings up deploy/compose.yaml with podman-compose
# (about 1.5 min warm, a few minutes from a cold image cache). It skips, saying why, where podman
# cannot run containers (not root, a tool missing, podman refused to start a container).

# ccache keyed on paths relative to the checkout, so a fresh clone elsewhere reuses the cache.
export CCACHE_BASEDIR="$PWD"
BUILD_DIR=${REACQ_BUILD_DIR:-build}
JOBS=${REACQ_JOBS:-$(nproc)}
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DREACQ_WERROR=ON
cmake --build "$BUILD_DIR" -j "$JOBS"

# A throwaway PostgreSQL cluster for the PostgreSQL cases (tests/pg/start-pg.sh: initdb + pg_ctl
# as the postgres user, a free loopback port), stopped at the end, on failure too.
PG_DIR=$(mktemp -d "${TMPDIR:-/tmp}/reacq-pg-XXXXXX")
if tests/pg/start-pg.sh start "$PG_DIR"; then
  trap 'tests/pg/start-pg.sh stop "$PG_DIR"' EXIT
  # shellcheck disable=SC1091
  source "$PG_DIR/env"
else
  echo "test: PostgreSQL could not be started; its cases will skip, saying so" >&2
  rm -rf "$PG_DIR"
fi

# Tests labelled `long` (e.g. the 100-trial crash injection) run only with REACQ_LONG=1.
LONG_ARGS=(-LE '^long$')
if [ "${REACQ_LONG:-0}" = 1 ]; then LONG_ARGS=(); fi
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" --timeout 900 "${LONG_ARGS[@]}" "$@"
# With no ctest arguments (CI's full run), also:
# - the server's stream and watch tests under ThreadSanitizer, in their own build (build-tsan,
#   only that test binary): scripts/sanitize.sh tsan. REACQ_TSAN=0 skips it.
# - the unit and server tests under ASan + UBSan (build-asan): scripts/sanitize.sh asan, with
#   REACQ_ASAN=1 only (a second full build of core and server).
# - a short run of every fuzz harness (label `fuzz`, a few seconds each) in their clang-14 build
#   (build-fuzz): scripts/fuzz.sh. REACQ_FUZZ=0 skips it.
if [ $# -eq 0 ]; then
  if [ "${REACQ_TSAN:-1}" = 1 ]; then REACQ_JOBS="$JOBS" scripts/sanitize.sh tsan; fi
  if [ "${REACQ_ASAN:-0}" = 1 ]; then REACQ_JOBS="$JOBS" scripts/sanitize.sh asan; fi
  if [ "${REACQ_FUZZ:-1}" = 1 ]; then REACQ_JOBS="$JOBS" scripts/fuzz.sh; fi
fi
