#!/usr/bin/env bash
# The Kubernetes manifests' database roles on a real PostgreSQL (ctest label pg): the init script
# of deploy/kubernetes/postgres-statefulset.yaml (ConfigMap reacq-postgres-init, run as the
# official image runs /docker-entrypoint-initdb.d: psql as POSTGRES_USER on POSTGRES_DB) on a
# cluster of the test's own; then reacq-server --migrate as the owner, and a reacq-server as
# reacq_serving that serves, takes a Teach and lists it; reacq_serving is no superuser and cannot
# create a table. Prints "ok N - ..." or "FAIL: ..." (exit 1); exit 77 where PostgreSQL cannot
# be started. What it cannot show: the official image itself, password authentication (the
# test cluster trusts loopback).
#   pg_roles_test.sh BUILD_DIR SOURCE_DIR
set -uo pipefail
BUILD=$1 SRC=$2
# shellcheck source=script_lib.sh
source "$SRC/tests/pg/script_lib.sh" roles
if ! "$SRC/tests/pg/start-pg.sh" start "$TMP/pg" >"$TMP/start.log" 2>&1; then
  echo "SKIP: PostgreSQL could not be started: $(tail -3 "$TMP/start.log" | tr '\n' ' ')"
  exit 77
fi
port=$(cat "$TMP/pg/port")
as_pg() { if [[ $(id -u) -eq 0 ]]; then runuser -u postgres -- "$@"; else "$@"; fi; }
psql_admin() { as_pg psql -h 127.0.0.1 -p "$port" -U postgres -At -v ON_ERROR_STOP=1 "$@"; }
# The official image's setup: POSTGRES_USER (a superuser there) owns POSTGRES_DB.
psql_admin -c "CREATE ROLE reacq LOGIN SUPERUSER" -c "CREATE DATABASE reacq OWNER reacq" postgres >/dev/null ||
  fail "creating the owner and the database"
python3 - "$SRC/deploy/kubernetes/postgres-statefulset.yaml" "$TMP/init.sh" <<'PY' || fail "no init script in the manifest"
import sys, yaml
docs = [d for d in yaml.safe_load_all(open(sys.argv[1])) if d]
cm = next(d for d in docs if d["kind"] == "ConfigMap" and d["metadata"]["name"] == "reacq-postgres-init")
(name, script), = cm["data"].items()
open(sys.argv[2], "w").write(script)
PY
chmod 755 "$TMP/init.sh"
if ! as_pg env PGHOST=127.0.0.1 PGPORT="$port" POSTGRES_USER=reacq POSTGRES_DB=reacq \
     REACQ_SERVING_PASSWORD="pw'with\"quotes" sh "$TMP/init.sh" >"$TMP/init.out" 2>&1; then
  fail "the manifest's init script: $(cat "$TMP/init.out")"
fi
[[ $(psql_admin -c "SELECT rolsuper OR rolcreatedb OR rolcreaterole FROM pg_roles WHERE rolname = 'reacq_serving'" postgres) == f ]] ||
  fail "reacq_serving is missing or has more than login rights"
ok "the manifest's init script made reacq_serving (login only; a password with quotes)"

owner=postgresql://reacq@127.0.0.1:$port/reacq
serving=postgresql://reacq_serving@127.0.0.1:$port/reacq
"$SERVER" --migrate --db "$owner" >"$TMP/migrate.out" 2>&1 && grep -q "from schema version 0 to [0-9]" "$TMP/migrate.out" ||
  fail "--migrate as the owner: $(cat "$TMP/migrate.out")"
ok "reacq-server --migrate as the owner: $(cat "$TMP/migrate.out")"
rm -f "$TMP/s.port"
"$SERVER" --listen 127.0.0.1:0 --port-file "$TMP/s.port" --workers 1 --db "$serving" >"$TMP/server.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 100); do [[ -s $TMP/s.port ]] && break; sleep 0.1; done
addr=127.0.0.1:$(cat "$TMP/s.port" 2>/dev/null)
for _ in $(seq 100); do [[ $(timeout 5 "$CTL" --server "$addr" health 2>/dev/null) == SERVING ]] && break; sleep 0.1; done
[[ $(timeout 5 "$CTL" --server "$addr" health 2>/dev/null) == SERVING ]] || fail "the server as reacq_serving is not SERVING"
timeout 60 "$CTL" --server "$addr" teach --image "$SRC/samples/box.png" --polygon "4,4 319,4 319,218 4,218" \
  --name box >"$TMP/teach.out" 2>&1 || fail "teach as reacq_serving: $(cat "$TMP/teach.out")"
timeout 30 "$CTL" --server "$addr" list 2>&1 | grep -q box || fail "list as reacq_serving"
ok "reacq-server as reacq_serving serves, takes a Teach and lists it"
if as_pg psql -h 127.0.0.1 -p "$port" -U reacq_serving -At -c "CREATE TABLE t (x int)" reacq >"$TMP/ddl.out" 2>&1; then
  fail "reacq_serving could create a table"
fi
grep -q "permission denied" "$TMP/ddl.out" || fail "CREATE TABLE as reacq_serving: $(cat "$TMP/ddl.out")"
ok "reacq_serving cannot create a table (permission denied)"
echo "$N passed, 0 failed"
