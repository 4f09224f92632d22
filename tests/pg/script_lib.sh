# What the PostgreSQL test scripts share (pg_tls_test.sh, pg_roles_test.sh): a scratch folder,
# the servers they start, cleanup on exit, and TAP-like ok/fail. Sourced after BUILD and SRC:
#   source "$SRC/tests/pg/script_lib.sh" NAME     (the scratch folder is /tmp/reacq-pg-NAME.*)
SERVER=$BUILD/server/reacq-server CTL=$BUILD/client/cli/reacqctl
TMP=$(mktemp -d "/tmp/reacq-pg-$1.XXXXXX")
chmod 755 "$TMP"
PIDS=()
cleanup() {
  local pid
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
  "$SRC/tests/pg/start-pg.sh" stop "$TMP/pg" >/dev/null 2>&1
  rm -rf "$TMP"
}
trap cleanup EXIT
N=0
ok() { N=$((N + 1)); echo "ok $N - $*"; }
fail() {
  echo "FAIL: $*"
  for f in "$TMP"/*.log; do [[ -f $f ]] && { echo "---- $(basename "$f")"; tail -n 15 "$f"; }; done
  exit 1
}
