#!/usr/bin/env bash
# The README's main command: a real job against reacq-server through its public API.
#   1. builds reacq-server, reacqctl and the frame generator (always the incremental build);
#   2. starts reacq-server on its default SQLite store ($XDG_DATA_HOME/reacq/objects.db, with
#      XDG_DATA_HOME pointed at the demo directory so that your own store is left alone);
#   3. teaches the box of samples/box.png with reacqctl;
#   4. streams samples/box_in_scene.png and a few warped copies of it on one Detect stream and
#      prints the detections (and the views the server adds), writing annotated PNGs;
#   5. kills the server with SIGKILL, as a crash would, starts it again on the same file, and
#      shows that the object, its views and its id are still there.
# Idempotent: a second run replaces the demo's box instead of failing on ALREADY_EXISTS.
#
#   scripts/demo.sh [--user-store]
#     --user-store   use your real default store (~/.local/share/reacq/objects.db); the demo
#                    object is then named "reacq demo box" and only it is replaced.
# Environment: REACQ_BUILD_DIR (default build), REACQ_DEMO_DIR (default $REACQ_BUILD_DIR/demo).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)

USER_STORE=0
for arg in "$@"; do
  case "$arg" in
    --user-store) USER_STORE=1 ;;
    -h | --help) sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "demo.sh: unknown argument '$arg' (--help)" >&2; exit 2 ;;
  esac
done

BUILD_DIR=${REACQ_BUILD_DIR:-build}
DEMO_DIR=${REACQ_DEMO_DIR:-$BUILD_DIR/demo}
SERVER="$BUILD_DIR/server/reacq-server"
CTL="$BUILD_DIR/client/cli/reacqctl"
WARPS="$BUILD_DIR/tests/e2e/reacq-make-warps"

say() { printf '\n\033[1m== %s\033[0m\n' "$*"; }

# ---- 1. build ---------------------------------------------------------------------------------
# Always the incremental build (a no-op when nothing changed), so that after a pull or an edit
# the demo never runs stale binaries.
scripts/install-deps.sh
if [[ ! -f "$BUILD_DIR/CMakeCache.txt" ]]; then
  say "configuring $BUILD_DIR"
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
say "building reacq-server, reacqctl and reacq-make-warps in $BUILD_DIR (incremental)"
cmake --build "$BUILD_DIR" -j "${REACQ_JOBS:-$(nproc)}" --target reacq-server reacqctl reacq-make-warps

mkdir -p "$DEMO_DIR"
DEMO_DIR=$(cd "$DEMO_DIR" && pwd)
if [[ $USER_STORE == 1 ]]; then
  SERVER_ENV=()
  NAME="reacq demo box"
else
  SERVER_ENV=("XDG_DATA_HOME=$DEMO_DIR/data")
  NAME="box"
fi
rm -rf "$DEMO_DIR/frames" "$DEMO_DIR/annotated"
LOG="$DEMO_DIR/server.log"
: >"$LOG"

SERVER_PID=""
cleanup() {
  if [[ -n "$SERVER_PID" ]] && kill -0 "$SERVER_PID" 2>/dev/null; then
    kill -TERM "$SERVER_PID" 2>/dev/null || true
    wait "$SERVER_PID" 2>/dev/null || true
  fi
}
trap cleanup EXIT

# Starts reacq-server on its default store and a free loopback port; sets ADDR.
start_server() {
  rm -f "$DEMO_DIR/port"
  env "${SERVER_ENV[@]}" "$SERVER" --listen 127.0.0.1:0 --port-file "$DEMO_DIR/port" \
    >>"$LOG" 2>&1 &
  SERVER_PID=$!
  for _ in $(seq 1 200); do
    [[ -s "$DEMO_DIR/port" ]] && break
    if ! kill -0 "$SERVER_PID" 2>/dev/null; then
      echo "demo.sh: reacq-server exited; its log:" >&2
      cat "$LOG" >&2
      exit 1
    fi
    sleep 0.05
  done
  [[ -s "$DEMO_DIR/port" ]] || { echo "demo.sh: reacq-server did not start" >&2; cat "$LOG" >&2; exit 1; }
  ADDR="127.0.0.1:$(cat "$DEMO_DIR/port")"
}

ctl() { "$CTL" --server "$ADDR" "$@"; }

# ---- 2. the server -----------------------------------------------------------------------------
say "starting reacq-server on its default SQLite store"
start_server
# (reacqctl's JSON keys are sorted: an object's own "id" comes before its views' ids.)
json_field() { grep -o "\"$1\":\"\{0,1\}[^,\"}]*" | head -n1 | sed "s/^\"$1\":\"\{0,1\}//"; }
STORE=$(ctl --json info | json_field store)
echo "reacq-server pid $SERVER_PID listening on $ADDR"
echo "object database: ${STORE#sqlite:}"
echo "server log:      $LOG"
ctl health

# ---- 3. teach ----------------------------------------------------------------------------------
# A previous run's demo object is replaced (this is what makes the demo idempotent).
if OLD=$(ctl --json query "$NAME" 2>/dev/null); then
  OLD_ID=$(echo "$OLD" | json_field id)
  say "replacing '$NAME' (object $OLD_ID) from a previous run"
  ctl delete "$OLD_ID"
fi
# samples/box.png is 324x223 and the box fills it: the gesture runs 4 px inside the border.
say "teaching '$NAME' from samples/box.png"
echo "\$ reacqctl teach --image samples/box.png --polygon \"4,4 319,4 319,218 4,218\" --name \"$NAME\""
ctl teach --image samples/box.png --polygon "4,4 319,4 319,218 4,218" --name "$NAME"
ID=$(ctl --json query "$NAME" | json_field id)

# ---- 4. detect ---------------------------------------------------------------------------------
say "making 5 warped copies of samples/box_in_scene.png (closer, rotated, at an angle)"
"$WARPS" samples/box_in_scene.png "$DEMO_DIR/frames" 5 | sed 's/^/  /'
# The close-ups first, the original scene last: there the box is at about half the size it was
# taught at (a scale change over h_min = 1.2), and five frames have passed since the teach (the
# frame-gap floor without robot poses), so the server adds it as a new view of the model.
FRAMES=("$DEMO_DIR"/frames/warp_0{1,2,3,4,5}.png samples/box_in_scene.png)
say "streaming ${#FRAMES[@]} frames on one Detect stream"
echo "\$ reacqctl detect --annotate $DEMO_DIR/annotated ${FRAMES[*]}"
ctl detect --annotate "$DEMO_DIR/annotated" "${FRAMES[@]}"
say "the object after the stream"
ctl get "$ID"

# ---- 5. crash and restart ------------------------------------------------------------------------
say "kill -9 reacq-server (a crash), then start it again on the same database"
kill -KILL "$SERVER_PID"
wait "$SERVER_PID" 2>/dev/null || true
SERVER_PID=""
start_server
echo "reacq-server pid $SERVER_PID listening on $ADDR"
echo "\$ reacqctl list"
ctl list
echo "\$ reacqctl query \"$NAME\""
ctl query "$NAME"
say "reacquiring after the restart (same id $ID)"
ctl detect samples/box_in_scene.png

say "done"
echo "annotated frames: $DEMO_DIR/annotated/"
ls "$DEMO_DIR/annotated" | sed 's/^/  /'
echo "object database:  ${STORE#sqlite:}   (run the demo again: the box is replaced, not duplicated)"
