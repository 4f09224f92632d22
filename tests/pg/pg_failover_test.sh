#!/usr/bin/env bash
# A PostgreSQL failover under two streaming reacq-servers (ctest label pg): a primary of the
# test's own (tests/pg/start-pg.sh), a hot standby made from it with pg_basebackup -R and
# synchronous replication (so that an acknowledged commit is on the standby too), and both
# servers on the two-host URI postgresql://...@PRIMARY,STANDBY/db, which the store connects with
# target_session_attrs=read-write. Then the primary is stopped (immediate: a crash) and the
# standby promoted while a Detect stream runs on B and a writer teaches on A and B. Checks: at
# start both servers chose the primary (the standby is read-only); the Detect stream finds the
# object in every frame through the failover; Teaches fail UNAVAILABLE (nothing else) until the
# new primary takes them; every acknowledged Teach, before and after, is on both servers at the
# end. Then a switchover (phase 2, below): the primary demoted under the servers' live
# connections. Prints "ok N - ...", the timings, or "FAIL: ..." (exit 1); exit 77 (skipped)
# where PostgreSQL cannot be started.
#   pg_failover_test.sh BUILD_DIR SOURCE_DIR
set -uo pipefail
BUILD=$1 SRC=$2
SERVER=$BUILD/server/reacq-server CTL=$BUILD/client/cli/reacqctl
BOX=$SRC/samples/box.png SCENE=$SRC/samples/box_in_scene.png
BOX_POLY="4,4 319,4 319,218 4,218" W_POLY="300,250 511,250 511,383 300,383"
TMP=$(mktemp -d /tmp/reacq-pg-failover.XXXXXX)
chmod 755 "$TMP"
PIDS=()
BIN=
as_pg() { if [[ $(id -u) -eq 0 ]]; then runuser -u postgres -- "$@"; else "$@"; fi; }
cleanup() {
  local pid
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
  [[ -n $BIN && -d $TMP/standby/data ]] &&
    as_pg "$BIN/pg_ctl" -D "$TMP/standby/data" -m immediate -w stop >/dev/null 2>&1
  "$SRC/tests/pg/start-pg.sh" stop "$TMP/primary" >/dev/null 2>&1
  rm -rf "$TMP"
}
trap cleanup EXIT
N=0
ok() { N=$((N + 1)); echo "ok $N - $*"; }
fail() {
  echo "FAIL: $*"
  for f in "$TMP"/*.log "$TMP"/standby/postgres.log; do
    [[ -f $f ]] && { echo "---- $(basename "$f")"; tail -n 15 "$f"; }
  done
  exit 1
}
now_ms() { echo $(($(date +%s%N) / 1000000)); }

if ! "$SRC/tests/pg/start-pg.sh" start "$TMP/primary" >"$TMP/start.log" 2>&1; then
  echo "SKIP: PostgreSQL could not be started: $(tail -3 "$TMP/start.log" | tr '\n' ' ')"
  exit 77
fi
for d in /usr/lib/postgresql/*/bin; do [[ -x $d/pg_basebackup ]] && BIN=$d; done
[[ -n $BIN ]] || fail "no pg_basebackup"
P1=$(cat "$TMP/primary/port")
psql1() { as_pg "$BIN/psql" -h 127.0.0.1 -p "$P1" -U postgres -At -v ON_ERROR_STOP=1 "$@"; }
psql1 -c "CREATE DATABASE reacq" postgres >/dev/null || fail "CREATE DATABASE"

# The standby: pg_basebackup -R (standby.signal, primary_conninfo), on a port of its own.
P2=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
mkdir -p "$TMP/standby/sock" && chown -R postgres: "$TMP/standby" 2>/dev/null
as_pg "$BIN/pg_basebackup" -h 127.0.0.1 -p "$P1" -U postgres -D "$TMP/standby/data" -R \
  -X stream --checkpoint=fast >"$TMP/basebackup.log" 2>&1 || fail "pg_basebackup"
sed -i "s/^primary_conninfo = '/primary_conninfo = 'application_name=standby /" \
  "$TMP/standby/data/postgresql.auto.conf"
as_pg "$BIN/pg_ctl" -D "$TMP/standby/data" -l "$TMP/standby/postgres.log" -w -t 30 \
  -o "-p $P2 -k $TMP/standby/sock -c listen_addresses=127.0.0.1" start >/dev/null ||
  fail "the standby did not start"
for _ in $(seq 100); do
  [[ $(psql1 -c "SELECT count(*) FROM pg_stat_replication WHERE state = 'streaming'" postgres) == 1 ]] && break
  sleep 0.1
done
# Synchronous: a commit is acknowledged once the standby has it.
psql1 -c "ALTER SYSTEM SET synchronous_standby_names = 'standby'" -c "SELECT pg_reload_conf()" postgres >/dev/null
for _ in $(seq 100); do
  [[ $(psql1 -c "SELECT sync_state FROM pg_stat_replication" postgres) == sync ]] && break
  sleep 0.1
done
[[ $(psql1 -c "SELECT sync_state FROM pg_stat_replication" postgres) == sync ]] ||
  fail "the standby is not a synchronous one: $(psql1 -c 'SELECT * FROM pg_stat_replication' postgres)"
[[ $(as_pg "$BIN/psql" -h 127.0.0.1 -p "$P2" -U postgres -At -c "SELECT pg_is_in_recovery()" postgres) == t ]] ||
  fail "the standby is not in recovery"
ok "primary on $P1, hot standby on $P2 (pg_basebackup -R), synchronous replication"

# The standby first in the URI: target_session_attrs=read-write skips it.
URI=postgresql://postgres@127.0.0.1:$P2,127.0.0.1:$P1/reacq
start_server() {  # start_server NAME: sets ADDR_NAME
  rm -f "$TMP/$1.port"
  "$SERVER" --listen 127.0.0.1:0 --port-file "$TMP/$1.port" --workers 1 --db "$URI" >"$TMP/$1.log" 2>&1 &
  PIDS+=($!)
  local _
  for _ in $(seq 100); do [[ -s $TMP/$1.port ]] && break; sleep 0.1; done
  [[ -s $TMP/$1.port ]] || fail "reacq-server $1 did not listen"
  printf -v "ADDR_$1" '%s' "127.0.0.1:$(cat "$TMP/$1.port")"
}
# The schema first, by reacq-server --migrate (as the servers would be run in a cluster); a second
# run has nothing to do; --migrate without a PostgreSQL URI is a usage error.
"$SERVER" --migrate --db "$URI" >"$TMP/migrate.out" 2>&1 || fail "--migrate: $(cat "$TMP/migrate.out")"
grep -q "brought from schema version 0 to [0-9]" "$TMP/migrate.out" || fail "--migrate said: $(cat "$TMP/migrate.out")"
"$SERVER" --migrate --db "$URI" >"$TMP/migrate.out" 2>&1 && grep -q "nothing to do" "$TMP/migrate.out" ||
  fail "a second --migrate: $(cat "$TMP/migrate.out")"
"$SERVER" --migrate --db "$TMP/x.db" >"$TMP/migrate.out" 2>&1
[[ $? -eq 2 ]] || fail "--migrate with a SQLite path did not exit 2: $(cat "$TMP/migrate.out")"
ok "reacq-server --migrate created the schema on the primary through the two-host URI; again: nothing to do; with a SQLite path: usage error"
start_server A
start_server B
serving() { [[ $(timeout 10 "$CTL" --server "$1" --timeout 3 health 2>/dev/null) == SERVING ]]; }
for a in "$ADDR_A" "$ADDR_B"; do
  for _ in $(seq 150); do serving "$a" && break; sleep 0.1; done
  serving "$a" || fail "$a not SERVING"
done
conns=$(psql1 -c "SELECT count(*) FROM pg_stat_activity WHERE datname = 'reacq' AND client_addr IS NOT NULL" postgres)
[[ $conns -ge 4 ]] || fail "the servers have $conns connections to the primary (expected 4)"
ok "both servers SERVING, their $conns connections on the primary although the standby is first in the URI"
ctl() { timeout 30 "$CTL" --server "$1" --timeout 10 "${@:2}"; }
ctl "$ADDR_A" teach --image "$BOX" --polygon "$BOX_POLY" --name box >"$TMP/t.out" 2>&1 || fail "teach box: $(cat "$TMP/t.out")"
for _ in $(seq 50); do ctl "$ADDR_B" detect "$SCENE" 2>/dev/null | grep -q " box (id" && break; sleep 0.1; done
ctl "$ADDR_B" detect "$SCENE" 2>/dev/null | grep -q " box (id" || fail "B does not find box"
ok "box taught on A, found on B"

# A writer on A and B, a Detect stream on B; then the primary crashes and the standby is promoted.
: >"$TMP/acked"
(
  i=0
  while [[ ! -e $TMP/stop ]]; do
    i=$((i + 1))
    if ((i % 2)); then a=$ADDR_A; else a=$ADDR_B; fi
    if ctl "$a" teach --image "$SCENE" --polygon "$W_POLY" --name "w-$i" >"$TMP/w.out" 2>&1; then
      echo "w-$i $(now_ms)" >>"$TMP/acked"
    elif ! grep -q UNAVAILABLE "$TMP/w.out"; then
      echo "w-$i $(tr '\n' ' ' <"$TMP/w.out")" >>"$TMP/bad"
    fi
    sleep 0.1
  done
) &
writer=$!
PIDS+=($writer)
frames=(); for _ in $(seq 40); do frames+=("$SCENE"); done
ctl "$ADDR_B" detect "${frames[@]}" >"$TMP/stream.out" 2>&1 &
stream=$!
PIDS+=($stream)
sleep 1.5
t0=$(now_ms)
as_pg "$BIN/pg_ctl" -D "$TMP/primary/data" -m immediate -w stop >/dev/null || fail "stopping the primary"
as_pg "$BIN/pg_ctl" -D "$TMP/standby/data" -w promote >/dev/null || fail "pg_ctl promote"
t_promoted=$(now_ms)
back=0
for _ in $(seq 300); do
  if [[ -s $TMP/acked ]] && (( $(tail -1 "$TMP/acked" | awk '{print $2}') > t_promoted )); then back=1; break; fi
  sleep 0.1
done
((back)) || fail "no Teach acknowledged within 30 s of the promotion"
t_back=$(tail -1 "$TMP/acked" | awk '{print $2}')
ok "primary stopped (immediate) and the standby promoted in $((t_promoted - t0)) ms; a Teach acknowledged on the new primary $((t_back - t0)) ms after the stop"
for s in A B; do
  a=ADDR_$s
  ctl "${!a}" teach --image "$SCENE" --polygon "$W_POLY" --name "after-$s" >"$TMP/t.out" 2>&1 ||
    fail "teach on $s after the failover: $(cat "$TMP/t.out")"
  echo "after-$s 0" >>"$TMP/acked"
done
wait "$stream" || fail "the Detect stream on B broke: $(tail -3 "$TMP/stream.out")"
n=$(grep -c " box (id" "$TMP/stream.out")
[[ $n -eq 40 ]] || fail "the Detect stream on B found box in $n of 40 frames"
ok "the Detect stream on B found box in 40 of 40 frames through the failover"
touch "$TMP/stop"
wait "$writer"
[[ ! -s $TMP/bad ]] || fail "Teaches failed other than UNAVAILABLE: $(head -3 "$TMP/bad")"
mapfile -t acked < <(awk '{print $1}' "$TMP/acked")
for s in A B; do
  a=ADDR_$s
  good=0
  for _ in $(seq 50); do
    ctl "${!a}" --json list >"$TMP/list.$s" 2>/dev/null &&
      python3 - "$TMP/list.$s" box "${acked[@]}" <<'PY' && { good=1; break; }
import json, sys
have = {o["name"] for o in json.load(open(sys.argv[1]))}
missing = sorted(set(sys.argv[2:]) - have)
if missing: print("missing:", missing); sys.exit(1)
PY
    sleep 0.2
  done
  ((good)) || fail "server $s lacks acknowledged objects"
done
ok "all ${#acked[@]} acknowledged Teaches (before, during and after the failover) and box are on both servers"

# Phase 2, a switchover: the primary is demoted under the servers' live connections. The old
# primary is made a synchronous standby of the new one (pg_basebackup -R on its port, so the
# servers' URI names it), then the current primary is fenced with default_transaction_read_only
# (ALTER SYSTEM and a reload: its open sessions turn read-only at once, SQLSTATE 25006 on a
# write) and the standby promoted, with a third server C that only follows. Checks: every
# server's connections leave the fenced host (the writes' reconnect, and the follower's
# read-only check every 5 s for C, which does not write),
# Teaches fail only UNAVAILABLE until the new primary takes them, and every acknowledged Teach
# is on both servers.
psql2() { as_pg "$BIN/psql" -h 127.0.0.1 -p "$P2" -U postgres -At -v ON_ERROR_STOP=1 "$@"; }
rm -rf "$TMP/primary/data"
as_pg "$BIN/pg_basebackup" -h 127.0.0.1 -p "$P2" -U postgres -D "$TMP/primary/data" -R \
  -X stream --checkpoint=fast >"$TMP/basebackup2.log" 2>&1 || fail "pg_basebackup from the new primary"
sed -i "s/^primary_conninfo = '/primary_conninfo = 'application_name=standby1 /" \
  "$TMP/primary/data/postgresql.auto.conf"
as_pg "$BIN/pg_ctl" -D "$TMP/primary/data" -l "$TMP/primary/postgres2.log" -w -t 30 \
  -o "-p $P1 -c listen_addresses=127.0.0.1" start >/dev/null || fail "the old primary did not start as a standby"
psql2 -c "ALTER SYSTEM SET synchronous_standby_names = 'standby1'" -c "SELECT pg_reload_conf()" postgres >/dev/null
for _ in $(seq 150); do
  [[ $(psql2 -c "SELECT sync_state FROM pg_stat_replication" postgres) == sync ]] && break
  sleep 0.1
done
[[ $(psql2 -c "SELECT sync_state FROM pg_stat_replication" postgres) == sync ]] ||
  fail "the old primary is not a synchronous standby: $(psql2 -c 'SELECT * FROM pg_stat_replication' postgres)"
# C: a third server that only follows (no stream, no writes): its follower must notice the fence.
start_server C
for _ in $(seq 150); do serving "$ADDR_C" && break; sleep 0.1; done
serving "$ADDR_C" || fail "$ADDR_C not SERVING"
live() { as_pg "$BIN/psql" -h 127.0.0.1 -p "$1" -U postgres -At -c \
  "SELECT count(*) FROM pg_stat_activity WHERE datname = 'reacq' AND client_addr IS NOT NULL AND pid <> pg_backend_pid()" postgres; }
conns=$(live "$P2")
[[ $conns -ge 6 ]] || fail "the servers have $conns connections on the new primary before the switchover (expected 6)"
ok "the old primary is a synchronous standby of the new one; the servers' $conns connections are live on the new primary"
: >"$TMP/acked2"
rm -f "$TMP/stop" "$TMP/bad"
(
  i=0
  while [[ ! -e $TMP/stop ]]; do
    i=$((i + 1))
    if ((i % 2)); then a=$ADDR_A; else a=$ADDR_B; fi
    if ctl "$a" teach --image "$SCENE" --polygon "$W_POLY" --name "s-$i" >"$TMP/w.out" 2>&1; then
      echo "s-$i $(now_ms)" >>"$TMP/acked2"
    elif ! grep -q UNAVAILABLE "$TMP/w.out"; then
      echo "s-$i $(tr '\n' ' ' <"$TMP/w.out")" >>"$TMP/bad"
    fi
    sleep 0.1
  done
) &
writer=$!
PIDS+=($writer)
ctl "$ADDR_B" detect "${frames[@]}" >"$TMP/stream2.out" 2>&1 &
stream=$!
PIDS+=($stream)
sleep 1.5
t0=$(now_ms)
psql2 -c "ALTER SYSTEM SET default_transaction_read_only = on" -c "SELECT pg_reload_conf()" postgres >/dev/null ||
  fail "fencing the primary"
as_pg "$BIN/pg_ctl" -D "$TMP/primary/data" -w promote >/dev/null || fail "pg_ctl promote of the old primary"
t_promoted=$(now_ms)
back=0
for _ in $(seq 300); do
  if [[ -s $TMP/acked2 ]] && (( $(tail -1 "$TMP/acked2" | awk '{print $2}') > t_promoted )); then back=1; break; fi
  sleep 0.1
done
((back)) || fail "no Teach acknowledged within 30 s of the switchover"
t_back=$(tail -1 "$TMP/acked2" | awk '{print $2}')
left=0
for _ in $(seq 150); do [[ $(live "$P2") == 0 ]] && { left=1; break; }; sleep 0.1; done
t_left=$(now_ms)
((left)) || fail "$(live "$P2") connections of the servers stay on the fenced host"
ok "primary fenced (read-only under live sessions) and the standby promoted in $((t_promoted - t0)) ms; a Teach acknowledged on the new primary $((t_back - t0)) ms after the fence; no server connection left on the fenced host $((t_left - t0)) ms after it"
grep -h "read-only" "$TMP/A.log" "$TMP/B.log" | head -2 | sed 's/^/  server log: /'
grep -q "read-only" "$TMP/A.log" "$TMP/B.log" || fail "the servers' logs do not say the host became read-only"
grep -q "became read-only" "$TMP/C.log" || fail "C's follower did not notice the fence: $(tail -3 "$TMP/C.log")"
wait "$stream" || fail "the Detect stream on B broke in the switchover: $(tail -3 "$TMP/stream2.out")"
n=$(grep -c " box (id" "$TMP/stream2.out")
[[ $n -eq 40 ]] || fail "the Detect stream on B found box in $n of 40 frames through the switchover"
touch "$TMP/stop"
wait "$writer"
[[ ! -s $TMP/bad ]] || fail "Teaches failed other than UNAVAILABLE in the switchover: $(head -3 "$TMP/bad")"
mapfile -t acked < <(awk '{print $1}' "$TMP/acked" "$TMP/acked2")
for s in A B C; do
  a=ADDR_$s
  good=0
  for _ in $(seq 50); do
    ctl "${!a}" --json list >"$TMP/list.$s" 2>/dev/null &&
      python3 - "$TMP/list.$s" box "${acked[@]}" <<'PY' && { good=1; break; }
import json, sys
have = {o["name"] for o in json.load(open(sys.argv[1]))}
missing = sorted(set(sys.argv[2:]) - have)
if missing: print("missing:", missing); sys.exit(1)
PY
    sleep 0.2
  done
  ((good)) || fail "server $s lacks acknowledged objects after the switchover"
done
ok "the Detect stream found box in 40 of 40 frames through the switchover; all ${#acked[@]} acknowledged Teaches are on A, B and C (which only follows)"
echo "$N passed, 0 failed"
