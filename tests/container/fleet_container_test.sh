#!/usr/bin/env bash
# The fleet in containers (ctest label `container`): deploy/compose.yaml brought up with
# podman-compose (PostgreSQL, three reacq-servers and the tablet gateway, TLS and tokens), from
# the image that scripts/build-image.sh makes: by default the Containerfile's run stage over this
# build's install tree (--from-install BUILD_DIR, a minute or two); REACQ_CONTAINER_FULL=1 builds
# the full two-stage image instead (the toolchain and a Release build inside: much longer).
#   fleet_container_test.sh BUILD_DIR SOURCE_DIR
# Steps: teach on server 1; find the object in a Detect stream on server 3; the tablet lists it
# (HTTPS, its own login, TLS and a token to server 2); server 2's process killed (-9) and brought
# back by its restart policy, loaded and serving; PostgreSQL restarted and mutations working again
# on every server; the three servers replaced one by one (stop, remove, a new container) while a
# writer teaches on all three and a Detect stream runs on another: every acknowledged Teach is on
# every server at the end. Prints "ok N - ..." per check, the timings, or "FAIL: ..." (exit 1).
# Exit 77 (ctest: skipped) with "SKIP: why" where podman cannot run containers here.
set -uo pipefail
BUILD=$(cd "${1:?usage: fleet_container_test.sh BUILD_DIR SOURCE_DIR}" && pwd)
SRC=$(cd "${2:?usage: fleet_container_test.sh BUILD_DIR SOURCE_DIR}" && pwd)
CTL=$BUILD/client/cli/reacqctl
BOX=$SRC/samples/box.png SCENE=$SRC/samples/box_in_scene.png
BOX_POLY="4,4 319,4 319,218 4,218"
# A region of the scene that is not the box: the writer's objects.
W_POLY="300,250 511,250 511,383 300,383"

skip() { echo "SKIP: $*"; exit 77; }
[[ $(id -u) -eq 0 ]] || skip "needs root (mmdebstrap and podman import make the base image)"
for tool in podman podman-compose mmdebstrap curl; do
  command -v "$tool" >/dev/null ||
    skip "$tool is missing (scripts/install-deps.sh --containers installs podman, runc, mmdebstrap, podman-compose)"
done
[[ -x $CTL ]] || { echo "FAIL: $CTL is not built"; exit 1; }

TMP=$(mktemp -d /tmp/reacq-container.XXXXXX)
PROJECT=reacq-ct-$$
# podman's settings for this test only (CONTAINERS_CONF): runc and cgroupfs, limits below the
# host's hard limits (podman's defaults are above those of these machines; crun refuses their
# cgroup layout). Every podman and podman-compose call below reads it.
runtime=runc
[[ -x /usr/sbin/runc ]] || runtime=crun
cat >"$TMP/containers.conf" <<EOF
[containers]
default_ulimits = ["nofile=16384:16384", "nproc=8192:8192"]
[engine]
runtime = "$runtime"
cgroup_manager = "cgroupfs"
events_logger = "file"
EOF
export CONTAINERS_CONF=$TMP/containers.conf
export REACQ_PODMAN_ARGS="--runtime $runtime --cgroup-manager=cgroupfs"
COMPOSE=(podman-compose -p "$PROJECT" -f "$SRC/deploy/compose.yaml")
BG=()
cleanup() {
  local pid
  for pid in "${BG[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${BG[@]}"; do wait "$pid" 2>/dev/null || true; done
  "${COMPOSE[@]}" down -v -t 5 >"$TMP/down.log" 2>&1
  podman network rm -f "${PROJECT}_default" >/dev/null 2>&1
  rm -rf "$TMP"
}
trap cleanup EXIT
N=0
ok() { N=$((N + 1)); echo "ok $N - $*"; }
fail() {
  echo "FAIL: $*"
  local c
  for c in postgres reacq-1 reacq-2 reacq-3 tablet; do
    podman container exists "${PROJECT}_${c}_1" || continue
    echo "---- $c"; podman logs --tail 15 "${PROJECT}_${c}_1" 2>&1
  done
  exit 1
}
now_ms() { echo $(($(date +%s%N) / 1000000)); }
TIMINGS=()
timing() { TIMINGS+=("$1: $2 ms"); }

# Can podman run a container at all here? (The base is made first if missing: ~30-90 s.)
t0=$(now_ms)
if ! "$SRC/scripts/build-image.sh" --help >/dev/null; then fail "scripts/build-image.sh --help"; fi
IMAGE=localhost/reacq-server:ctest
if [[ ${REACQ_CONTAINER_FULL:-0} = 1 ]]; then
  what="the full two-stage build"
  build_args=()
else
  what="the run stage over $BUILD's install tree"
  build_args=(--from-install "$BUILD")
fi
if ! "$SRC/scripts/build-image.sh" --tag "$IMAGE" --postgres "${build_args[@]}" >"$TMP/build.log" 2>&1; then
  if ! podman run --rm localhost/reacq-base:bookworm true >"$TMP/probe.log" 2>&1; then
    cat "$TMP/build.log"
    skip "podman cannot run a container here: $(tail -3 "$TMP/probe.log" | tr '\n' ' ')"
  fi
  cat "$TMP/build.log"
  fail "scripts/build-image.sh"
fi
grep 'took\|built' "$TMP/build.log" | sed 's/^/  /'
timing "image build ($what, with the PostgreSQL image)" $(($(now_ms) - t0))
ok "image $IMAGE built: $what"

# Secrets (TLS for reacq-1..3 and tablet, tokens), free loopback ports, the fleet up.
"$SRC/deploy/make-compose-secrets.sh" "$TMP/secrets" >/dev/null || fail "make-compose-secrets"
read -r P1 P2 P3 PT < <(python3 -c '
import socket
ss = [socket.socket() for _ in range(4)]
for s in ss: s.bind(("127.0.0.1", 0))
print(*[s.getsockname()[1] for s in ss])')
export REACQ_IMAGE=$IMAGE REACQ_POSTGRES_IMAGE=localhost/reacq-postgres:15
export REACQ_SECRETS=$TMP/secrets REACQ_PORT_1=$P1 REACQ_PORT_2=$P2 REACQ_PORT_3=$P3 REACQ_TABLET_PORT=$PT
export REACQ_PG_PASSWORD=$(openssl rand -hex 12)
PORT=([1]=$P1 [2]=$P2 [3]=$P3)
CA=$TMP/secrets/tls/ca.crt
ADMIN=(--tls-ca "$CA" --token-file "$TMP/secrets/auth/admin.token")
DETECT=(--tls-ca "$CA" --token-file "$TMP/secrets/auth/detect.token")
ctl() {  # ctl SERVER(1..3) TOKEN(admin|detect) ARGS...
  local s=$1 who=$2; shift 2
  local -n creds=${who^^}
  timeout 60 "$CTL" --server "127.0.0.1:${PORT[$s]}" "${creds[@]}" --timeout 20 "$@"
}
serving() { timeout 10 "$CTL" --server "127.0.0.1:${PORT[$1]}" --tls-ca "$CA" --timeout 3 health >/dev/null 2>&1; }
wait_serving() {  # wait_serving SERVER SECONDS
  local i
  for ((i = 0; i < $2 * 10; i++)); do serving "$1" && return 0; sleep 0.1; done
  return 1
}
has_names() {  # has_names SERVER NAME...: every NAME is in the server's list
  local s=$1; shift
  ctl "$s" detect --json list >"$TMP/list.$s" 2>&1 || return 1
  python3 - "$TMP/list.$s" "$@" <<'PY'
import json, sys
names = {o["name"] for o in json.load(open(sys.argv[1]))}
sys.exit(0 if set(sys.argv[2:]) <= names else 1)
PY
}
wait_names() {  # wait_names SERVER SECONDS NAME...
  local s=$1 secs=$2 i; shift 2
  for ((i = 0; i < secs * 5; i++)); do has_names "$s" "$@" && return 0; sleep 0.2; done
  return 1
}
container() { echo "${PROJECT}_$1_1"; }

t0=$(now_ms)
"${COMPOSE[@]}" up -d --no-build >"$TMP/up.log" 2>&1 || { cat "$TMP/up.log"; fail "podman-compose up"; }
for s in 1 2 3; do wait_serving "$s" 120 || fail "reacq-$s is not serving 120 s after podman-compose up"; done
timing "podman-compose up to three servers serving (TLS health)" $(($(now_ms) - t0))
ok "podman-compose up: PostgreSQL, reacq-1..3 serving over TLS, the tablet started"
ctl 1 detect info >"$TMP/info" 2>&1 || fail "info: $(cat "$TMP/info")"
grep -q "postgresql" "$TMP/info" || fail "reacq-1 is not on PostgreSQL: $(cat "$TMP/info")"
if timeout 20 "$CTL" --server "127.0.0.1:$P1" --tls-ca "$CA" info >"$TMP/notoken" 2>&1; then
  fail "info without a token was answered"
fi
grep -q UNAUTHENTICATED "$TMP/notoken" || fail "info without a token: $(cat "$TMP/notoken")"
if ctl 1 detect teach --image "$BOX" --polygon "$BOX_POLY" --name nope >"$TMP/t" 2>&1; then
  fail "Teach with a detect token was accepted"
fi
grep -q PERMISSION_DENIED "$TMP/t" || fail "Teach with a detect token: $(cat "$TMP/t")"
ok "tokens enforced in the container: no token UNAUTHENTICATED, Teach with a detect token PERMISSION_DENIED"

# 1. Teach on server 1, find it in a Detect stream on server 3.
ctl 1 admin teach --image "$BOX" --polygon "$BOX_POLY" --name box >"$TMP/t" 2>&1 || fail "teach on reacq-1: $(cat "$TMP/t")"
t0=$(now_ms)
ok "taught on reacq-1: $(cat "$TMP/t")"
found=0
for _ in $(seq 50); do
  ctl 3 detect detect "$SCENE" >"$TMP/d" 2>&1 || fail "detect on reacq-3: $(cat "$TMP/d")"
  if grep -q " box (id" "$TMP/d"; then found=1; break; fi
  sleep 0.2
done
((found)) || fail "reacq-3 never found box: $(cat "$TMP/d")"
timing "Teach acknowledged on reacq-1 to a detection on reacq-3" $(($(now_ms) - t0))
ok "reacq-3 found it in a Detect stream: $(grep -o 'box (id [0-9]*) confidence [0-9.]*' "$TMP/d")"

# 2. The tablet gateway (HTTPS; it talks to reacq-2 with TLS and the admin token).
CURL=(curl -s --max-time 20 --cacert "$CA" -c "$TMP/jar" -b "$TMP/jar" -o "$TMP/curl.out" -w '%{http_code}')
URL=https://127.0.0.1:$PT/
code=000
for _ in $(seq 50); do
  code=$("${CURL[@]}" "$URL") && [[ $code == 200 ]] && break
  sleep 0.2
done
[[ $code == 200 ]] || fail "tablet page: HTTP $code"
# A mutation needs an Origin that matches the gateway (issue 32), as a browser sends it.
code=$("${CURL[@]}" -X POST "${URL}api/login" -H 'Content-Type: application/json' \
  -H "Origin: https://127.0.0.1:$PT" -d "{\"token\":\"$(cat "$TMP/secrets/auth/tablet-login.token")\"}")
[[ $code == 200 ]] || fail "tablet login: HTTP $code $(cat "$TMP/curl.out")"
code=$("${CURL[@]}" "${URL}api/objects")
[[ $code == 200 ]] && grep -q '"name":"box"' "$TMP/curl.out" ||
  fail "tablet objects: HTTP $code $(cat "$TMP/curl.out")"
ok "the tablet serves HTTPS, logs in, and lists box through reacq-2"

# 3. Server 2's process killed: its restart policy brings it back, it loads and serves.
c2=$(container reacq-2)
pid=$(podman inspect -f '{{.State.Pid}}' "$c2")
restarts=$(podman inspect -f '{{.RestartCount}}' "$c2")
t0=$(now_ms)
kill -9 "$pid" || fail "kill -9 $pid (reacq-2)"
back=0
for _ in $(seq 300); do
  sleep 0.1
  read -r npid nrest < <(podman inspect -f '{{.State.Pid}} {{.RestartCount}}' "$c2")
  if [[ $npid != 0 && $npid != "$pid" && $nrest -gt $restarts ]]; then back=1; break; fi
done
((back)) || fail "reacq-2 was not restarted 30 s after kill -9"
wait_serving 2 60 || fail "reacq-2 restarted but not serving"
timing "kill -9 of reacq-2 to serving again (restart policy)" $(($(now_ms) - t0))
has_names 2 box || fail "reacq-2 after its restart lacks box: $(cat "$TMP/list.2")"
ctl 2 admin teach --image "$SCENE" --polygon "$W_POLY" --name after-kill >"$TMP/t" 2>&1 ||
  fail "teach on the restarted reacq-2: $(cat "$TMP/t")"
wait_names 1 20 after-kill || fail "reacq-1 never got after-kill"
ok "reacq-2 killed (-9), restarted by podman (restart count $restarts -> $nrest), loaded box, took a Teach that reacq-1 has"

# 4. PostgreSQL restarted: the servers reconnect and mutations work again.
t0=$(now_ms)
podman restart -t 10 "$(container postgres)" >/dev/null || fail "podman restart postgres"
t_pg=$(now_ms)
refused=0 back=0
for _ in $(seq 120); do
  if ctl 3 admin teach --image "$SCENE" --polygon "$W_POLY" --name after-pg >"$TMP/t" 2>&1; then
    back=1; break
  fi
  refused=$((refused + 1))
  grep -q "UNAVAILABLE" "$TMP/t" || fail "a Teach while PostgreSQL restarts failed other than UNAVAILABLE: $(cat "$TMP/t")"
  sleep 0.5
done
((back)) || fail "no Teach succeeded on reacq-3 within 60 s of PostgreSQL's restart: $(cat "$TMP/t")"
timing "podman restart of PostgreSQL (itself $((t_pg - t0)) ms) to a Teach acknowledged on reacq-3" $(($(now_ms) - t0))
for s in 1 2; do
  wait_names "$s" 30 after-pg || fail "reacq-$s did not get after-pg after PostgreSQL's restart"
  ctl "$s" admin teach --image "$SCENE" --polygon "$W_POLY" --name "after-pg-$s" >"$TMP/t" 2>&1 ||
    fail "teach on reacq-$s after PostgreSQL's restart: $(cat "$TMP/t")"
done
ok "PostgreSQL restarted: a Teach on reacq-3 acknowledged again ($refused refused UNAVAILABLE meanwhile), reacq-1 and reacq-2 got it and took Teaches of their own"

# 5. The servers replaced one by one while a writer teaches on all three and a Detect stream
#    runs on another server; no acknowledged Teach may be lost.
: >"$TMP/acked"
writer() {
  local i=0 s
  while [[ ! -e $TMP/stop-writer ]]; do
    i=$((i + 1)); s=$((i % 3 + 1))
    if ctl "$s" admin teach --image "$SCENE" --polygon "$W_POLY" --name "w-$i" >"$TMP/w.out" 2>&1; then
      echo "w-$i" >>"$TMP/acked"
    else
      echo "w-$i reacq-$s: $(tr '\n' ' ' <"$TMP/w.out")" >>"$TMP/refused"
    fi
    sleep 0.2
  done
}
writer &
BG+=($!)
wpid=$!
frames=()
for _ in $(seq 15); do frames+=("$SCENE"); done
for s in 1 2 3; do
  other=$((s % 3 + 1))
  ctl "$other" detect detect "${frames[@]}" >"$TMP/stream.$s" 2>&1 &
  spid=$!
  c=$(container "reacq-$s")
  t0=$(now_ms)
  podman stop -t 15 "$c" >/dev/null 2>&1 || fail "podman stop $c"
  podman rm "$c" >/dev/null 2>&1 || fail "podman rm $c"
  "${COMPOSE[@]}" up -d --no-build --no-deps "reacq-$s" >"$TMP/up.$s.log" 2>&1
  wait_serving "$s" 120 || { cat "$TMP/up.$s.log"; fail "the new reacq-$s is not serving"; }
  timing "reacq-$s replaced: stop to the new container serving" $(($(now_ms) - t0))
  wait "$spid" || fail "the Detect stream on reacq-$other during reacq-$s's replacement: $(tail -3 "$TMP/stream.$s")"
  n=$(grep -c " box (id" "$TMP/stream.$s")
  [[ $n -eq 15 ]] || fail "the Detect stream on reacq-$other found box in $n of 15 frames: $(cat "$TMP/stream.$s")"
  ok "reacq-$s replaced by a new container; the Detect stream on reacq-$other found box in 15 of 15 frames meanwhile"
done
sleep 1
touch "$TMP/stop-writer"
wait "$wpid"
mapfile -t acked <"$TMP/acked"
((${#acked[@]} > 0)) || fail "the writer got no Teach acknowledged"
for s in 1 2 3; do
  wait_names "$s" 30 box after-kill after-pg "${acked[@]}" ||
    fail "reacq-$s lacks acknowledged objects: $(python3 -c '
import json, sys
have = {o["name"] for o in json.load(open(sys.argv[1]))}
print(sorted(set(sys.argv[2:]) - have))' "$TMP/list.$s" "${acked[@]}")"
done
refused=0; [[ -f $TMP/refused ]] && refused=$(wc -l <"$TMP/refused")
ok "every acknowledged Teach of the rolling replacement (${#acked[@]}; $refused refused while a server was down) is on all three servers"
if [[ -f $TMP/refused ]]; then sed 's/^/  refused: /' "$TMP/refused" | head -5; fi

echo "timings:"
printf '  %s\n' "${TIMINGS[@]}"
echo "$N passed, 0 failed"
