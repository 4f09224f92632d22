#!/usr/bin/env bash
# The tests under sanitizers, each in a build directory of its own (REACQ_SANITIZE, CMakeLists.txt),
# building only the tests it runs:
#   scripts/sanitize.sh asan [ctest args...]  ASan + UBSan (no recovery, leaks checked):
#                                            the unit and server tests, in build-asan
#   scripts/sanitize.sh tsan [ctest args...]  TSan: the server's stream and watch tests, in build-tsan
# gRPC, protobuf, abseil and OpenCV come from Debian and are not instrumented; the only TSan
# suppressions (tests/sanitize/tsan.supp) are for frames inside those libraries.
set -euo pipefail
cd "$(dirname "$0")/.."
MODE=${1:?usage: scripts/sanitize.sh asan|tsan [ctest args...]}
shift
export CCACHE_BASEDIR="$PWD"
JOBS=${REACQ_JOBS:-$(nproc)}
SUPP="$PWD/tests/sanitize"
case "$MODE" in
  asan)
    BUILD_DIR=${REACQ_ASAN_BUILD_DIR:-build-asan}
    SANITIZE=address,undefined
    # The programs too: the server label's Python tests (metrics scrape, hostile HTTP clients)
    # run the real reacq-server, reacqctl and reacq-stream, here with ASan in them.
    TARGETS=(reacq_tests_unit reacq_tests_server reacq-server reacqctl reacq-stream)
    SELECT=(-L '^(unit|server)$')
    export REACQ_TEST_DEADLINE_SCALE=${REACQ_TEST_DEADLINE_SCALE:-3}
    export ASAN_OPTIONS="detect_leaks=1:detect_stack_use_after_return=1:strict_init_order=1:check_initialization_order=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
    export LSAN_OPTIONS="suppressions=$SUPP/lsan.supp:print_suppressions=0${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
    export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$SUPP/ubsan.supp${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
    ;;
  tsan)
    BUILD_DIR=${REACQ_TSAN_BUILD_DIR:-build-tsan}
    SANITIZE=thread
    TARGETS=(reacq_server_test)
    SELECT=(-R '^ServerTest\..*(Stream|Watch)')
    export REACQ_TEST_DEADLINE_SCALE=${REACQ_TEST_DEADLINE_SCALE:-5}
    export TSAN_OPTIONS="suppressions=$SUPP/tsan.supp:second_deadlock_stack=1:history_size=7${TSAN_OPTIONS:+:$TSAN_OPTIONS}"
    # OpenCV's parallel loops on the calling thread (TestServer::Start): on TBB's workers a
    # loop's reads of engine memory are joined by TBB's synchronisation, which TSan cannot see,
    # and their stacks are often lost, so no suppression can match them. Seen since tracks run
    # at 2 Hz (issue 30): a read of an object's entry that the test's server later freed. The
    # races between our own threads (worker pool, streams, tests) stay checked.
    export REACQ_TEST_SERIAL_OPENCV=1
    ;;
  *)
    echo "usage: scripts/sanitize.sh asan|tsan [ctest args...]" >&2
    exit 2
    ;;
esac
# -O1 with line tables: fast enough to build and run, stacks with file:line.
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" -DREACQ_WERROR=ON -DREACQ_SANITIZE="$SANITIZE" >/dev/null
cmake --build "$BUILD_DIR" -j "$JOBS" --target "${TARGETS[@]}"
# Long engine tests (augmentation approaches) take several times longer under ASan.
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" --timeout 2700 "${SELECT[@]}" "$@"
