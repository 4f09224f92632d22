#!/usr/bin/env bash
# reacq-server on a PostgreSQL that serves TLS only (ctest label pg): a cluster of its own started
# by tests/pg/start-pg.sh with ssl=on and the development certificates (plain TCP rejected), and
# the URI form of the manifests, sslmode=verify-full with the CA. Checks: the server loads, serves
# and takes a Teach over a TLS connection (pg_stat_ssl says so); with another CA it refuses the
# database (certificate verify failed) and stays NOT_SERVING; with sslmode=disable the database
# refuses it. Prints "ok N - ..." or "FAIL: ..." (exit 1); exit 77 (skipped) where PostgreSQL
# cannot be started.
#   pg_tls_test.sh BUILD_DIR SOURCE_DIR
set -uo pipefail
BUILD=$1 SRC=$2
# shellcheck source=script_lib.sh
source "$SRC/tests/pg/script_lib.sh" tls
"$SRC/scripts/make-dev-certs.sh" --out "$TMP/certs" >/dev/null || fail "make-dev-certs"
"$SRC/scripts/make-dev-certs.sh" --out "$TMP/other" >/dev/null || fail "make-dev-certs (other CA)"
chmod 644 "$TMP/certs/ca.crt" "$TMP/other/ca.crt"
if ! REACQ_PG_SSL_DIR=$TMP/certs "$SRC/tests/pg/start-pg.sh" start "$TMP/pg" >"$TMP/start.log" 2>&1; then
  echo "SKIP: PostgreSQL could not be started: $(tail -3 "$TMP/start.log" | tr '\n' ' ')"
  exit 77
fi
port=$(cat "$TMP/pg/port")
ok "PostgreSQL with ssl=on on 127.0.0.1:$port (hostssl only)"
base=postgresql://postgres@127.0.0.1:$port/postgres

start_server() {  # start_server NAME URI: sets ADDR
  local name=$1 uri=$2
  rm -f "$TMP/$name.port"
  "$SERVER" --listen 127.0.0.1:0 --port-file "$TMP/$name.port" --workers 1 --db "$uri" \
    >"$TMP/$name.log" 2>&1 &
  PIDS+=($!)
  local _
  for _ in $(seq 100); do [[ -s $TMP/$name.port ]] && break; sleep 0.1; done
  [[ -s $TMP/$name.port ]] || fail "reacq-server ($name) did not listen"
  ADDR=127.0.0.1:$(cat "$TMP/$name.port")
}
health() { timeout 10 "$CTL" --server "$1" --timeout 3 health 2>/dev/null; }

# 1. verify-full with the right CA: loads, serves, writes, over TLS.
start_server good "$base?sslmode=verify-full&sslrootcert=$TMP/certs/ca.crt"
for _ in $(seq 100); do [[ $(health "$ADDR") == SERVING ]] && break; sleep 0.1; done
[[ $(health "$ADDR") == SERVING ]] || fail "not SERVING with sslmode=verify-full and the right CA"
timeout 60 "$CTL" --server "$ADDR" teach --image "$SRC/samples/box.png" \
  --polygon "4,4 319,4 319,218 4,218" --name box >"$TMP/teach.out" 2>&1 ||
  fail "teach over the TLS database connection: $(cat "$TMP/teach.out")"
ssl_conns=$(cd / && runuser -u postgres -- psql -h "$TMP/pg/sock" -p "$port" -At -c \
  "SELECT count(*) FROM pg_stat_ssl s JOIN pg_stat_activity a USING (pid) WHERE a.client_addr IS NOT NULL AND s.ssl" postgres 2>&1)
plain_conns=$(cd / && runuser -u postgres -- psql -h "$TMP/pg/sock" -p "$port" -At -c \
  "SELECT count(*) FROM pg_stat_ssl s JOIN pg_stat_activity a USING (pid) WHERE a.client_addr IS NOT NULL AND NOT s.ssl" postgres 2>&1)
[[ $ssl_conns =~ ^[0-9]+$ && $ssl_conns -ge 2 && $plain_conns == 0 ]] ||
  fail "pg_stat_ssl: $ssl_conns TLS and $plain_conns plain TCP connections (expected >= 2 and 0)"
ok "sslmode=verify-full with the CA: SERVING, a Teach stored, its $ssl_conns connections are TLS (pg_stat_ssl)"

# 2. Another CA: the certificate is refused; the server keeps retrying, NOT_SERVING.
start_server wrongca "$base?sslmode=verify-full&sslrootcert=$TMP/other/ca.crt"
sleep 3
[[ $(health "$ADDR") != SERVING ]] || fail "SERVING with a CA that did not sign the database's certificate"
grep -q "certificate verify failed" "$TMP/wrongca.log" ||
  fail "no 'certificate verify failed' in the log with another CA"
ok "sslmode=verify-full with another CA: refused (certificate verify failed), NOT_SERVING, retrying"

# 3. No TLS: the database (hostssl only) refuses the connection.
start_server plain "$base?sslmode=disable"
sleep 3
[[ $(health "$ADDR") != SERVING ]] || fail "SERVING over plain TCP to a TLS-only database"
grep -q "pg_hba.conf rejects\|no encryption" "$TMP/plain.log" || fail "plain TCP: $(tail -2 "$TMP/plain.log")"
ok "sslmode=disable: the database refuses the plain connection; NOT_SERVING"
echo "$N passed, 0 failed"
