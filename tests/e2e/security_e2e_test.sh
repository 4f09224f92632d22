#!/usr/bin/env bash
# TLS, tokens and the tablet's guards end to end with the real binaries (ctest label e2e).
# Certificates are made at test time with openssl (scripts/make-dev-certs.sh): two unrelated
# sets A and B. Every check prints "ok N - ..." or "FAIL: ..." (exit 1).
#   security_e2e_test.sh BUILD_DIR SOURCE_DIR
set -uo pipefail
BUILD=$1 SRC=$2
SERVER_BIN=$BUILD/server/reacq-server
CTL=$BUILD/client/cli/reacqctl
STREAM=$BUILD/client/stream/reacq-stream
PLAN=$BUILD/client/planner/reacq-plan
TABLET=$BUILD/client/tablet/reacq-tablet
for bin in "$SERVER_BIN" "$CTL" "$STREAM" "$PLAN" "$TABLET"; do
  [[ -x $bin ]] || { echo "FAIL: $bin is not built"; exit 1; }
done
command -v openssl >/dev/null || { echo "FAIL: openssl is missing (scripts/install-deps.sh)"; exit 1; }

TMP=$(mktemp -d /tmp/reacq-security.XXXXXX)
PIDS=()
cleanup() {
  local pid
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
  rm -rf "$TMP"
}
trap cleanup EXIT
N=0
ok() { N=$((N + 1)); echo "ok $N - $*"; }
fail() {
  echo "FAIL: $*"
  local f
  for f in "$TMP"/*.log; do [[ -f $f ]] && { echo "---- $(basename "$f")"; tail -n 20 "$f"; }; done
  exit 1
}
# run NAME CMD...: runs with a 60 s limit; $TMP/NAME.out, $TMP/NAME.err, exit status in RC.
run() {
  local name=$1; shift
  timeout 60 "$@" >"$TMP/$name.out" 2>"$TMP/$name.err"
  RC=$?
}
expect_ok() {  # expect_ok WHAT NAME CMD...
  local what=$1; shift
  run "$@"
  [[ $RC -eq 0 ]] || fail "$what: exit $RC: $(cat "$TMP/$1.err")"
}
expect_code() {  # expect_code WHAT CODE NAME CMD...: fails with the gRPC code CODE
  local what=$1 code=$2; shift 2
  run "$@"
  [[ $RC -ne 0 ]] || fail "$what: succeeded, expected $code"
  grep -q "$code" "$TMP/$1.err" || fail "$what: expected $code, got: $(cat "$TMP/$1.err")"
}
start_server() {  # start_server NAME ARGS...: sets ADDR
  local name=$1; shift
  rm -f "$TMP/$name.port"
  "$SERVER_BIN" --listen 127.0.0.1:0 --port-file "$TMP/$name.port" --db :memory: --workers 1 "$@" \
    >"$TMP/$name.log" 2>&1 &
  PIDS+=($!)
  local _
  for _ in $(seq 300); do [[ -s $TMP/$name.port ]] && break; sleep 0.1; done
  [[ -s $TMP/$name.port ]] || fail "reacq-server ($name) did not start"
  ADDR=127.0.0.1:$(cat "$TMP/$name.port")
}

"$SRC/scripts/make-dev-certs.sh" --out "$TMP/a" >/dev/null || fail "make-dev-certs.sh (a)"
"$SRC/scripts/make-dev-certs.sh" --out "$TMP/b" >/dev/null || fail "make-dev-certs.sh (b)"
A=$TMP/a B=$TMP/b
BOX="$SRC/samples/box.png" SCENE="$SRC/samples/box_in_scene.png"
POLY="4,4 319,4 319,218 4,218"
cat >"$TMP/calib.yaml" <<'YAML'
%YAML:1.0
---
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
YAML

# ---- refusals at start ---------------------------------------------------------------------
for addr in 0.0.0.0:0 '[::]:0'; do
  run insecure timeout 20 "$SERVER_BIN" --listen "$addr" --db :memory:
  [[ $RC -eq 2 ]] || fail "--listen $addr without TLS: exit $RC, expected 2"
  grep -q "refusing to listen on .* without TLS" "$TMP/insecure.err" ||
    fail "--listen $addr without TLS: no reason given: $(cat "$TMP/insecure.err")"
done
ok "--listen 0.0.0.0 / [::] without TLS is refused (exit 2): $(grep -o 'refusing[^:]*' "$TMP/insecure.err")"
printf 'admin %s\nwriter %s\n' "$(openssl rand -hex 16)" "$(openssl rand -hex 16)" >"$TMP/bad-tokens.txt"
run badtokens timeout 20 "$SERVER_BIN" --listen 127.0.0.1:0 --db :memory: --auth-tokens "$TMP/bad-tokens.txt"
[[ $RC -eq 2 ]] && grep -q "bad-tokens.txt:2: unknown scope 'writer'" "$TMP/badtokens.err" ||
  fail "a bad token file: exit $RC: $(cat "$TMP/badtokens.err")"
ok "a bad token file is refused with its line: $(grep -o 'bad-tokens.txt:2[^(]*' "$TMP/badtokens.err")"
run badkey timeout 20 "$SERVER_BIN" --listen 127.0.0.1:0 --db :memory: \
  --tls-cert "$A/server.crt" --tls-key "$B/server.key"
[[ $RC -eq 2 ]] && grep -q "does not belong to the certificate" "$TMP/badkey.err" ||
  fail "a key of another certificate: exit $RC: $(cat "$TMP/badkey.err")"
ok "a TLS key that does not match its certificate is refused at start"
run tablet-insecure timeout 20 "$TABLET" --listen 0.0.0.0:0
[[ $RC -ne 0 ]] && grep -q "refusing to serve 0.0.0.0 without HTTPS" "$TMP/tablet-insecure.err" ||
  fail "reacq-tablet on 0.0.0.0 without HTTPS: exit $RC: $(cat "$TMP/tablet-insecure.err")"
ok "reacq-tablet on 0.0.0.0 without HTTPS is refused"
# Issue 32: TLS alone is not enough on a network address (tokens, or --allow-no-auth), and the
# metrics endpoint stays on loopback unless --metrics-allow-network.
run notokens timeout 20 "$SERVER_BIN" --listen 0.0.0.0:0 --db :memory: \
  --tls-cert "$A/server.crt" --tls-key "$A/server.key"
[[ $RC -eq 2 ]] && grep -q "without tokens" "$TMP/notokens.err" && grep -q -- "--allow-no-auth" "$TMP/notokens.err" ||
  fail "0.0.0.0 with TLS and no tokens: exit $RC: $(cat "$TMP/notokens.err")"
ok "--listen 0.0.0.0 with TLS but no --auth-tokens is refused (exit 2), naming --allow-no-auth"
run netmetrics timeout 20 "$SERVER_BIN" --listen 127.0.0.1:0 --db :memory: --metrics-listen 0.0.0.0:0
[[ $RC -eq 2 ]] && grep -q -- "--metrics-allow-network" "$TMP/netmetrics.err" ||
  fail "--metrics-listen 0.0.0.0: exit $RC: $(cat "$TMP/netmetrics.err")"
ok "--metrics-listen 0.0.0.0 without --metrics-allow-network is refused (exit 2)"
# The start-up placeholder (PostgreSQL not reachable yet) listens with the configured TLS: a
# plaintext client cannot connect (UNAVAILABLE); a TLS client reaches it, and it serves only
# health (UNIMPLEMENTED for reacq.v1).
start_server placeholder --db "postgresql://reacq@127.0.0.1:1/none" \
  --tls-cert "$A/server.crt" --tls-key "$A/server.key" --auth-tokens "$A/tokens.txt"
PLACEHOLDER_PID=${PIDS[-1]}
expect_code "plaintext client against the placeholder" UNAVAILABLE placeholder-plain \
  "$CTL" --server "$ADDR" --timeout 5 --token-file "$A/detect.token" info
expect_code "TLS client against the placeholder" UNIMPLEMENTED placeholder-tls \
  "$CTL" --server "$ADDR" --timeout 5 --tls-ca "$A/ca.crt" --token-file "$A/detect.token" info
kill "$PLACEHOLDER_PID" 2>/dev/null || true
ok "the start-up placeholder serves TLS only (plaintext: UNAVAILABLE; TLS: UNIMPLEMENTED, health only)"

# ---- TLS + tokens --------------------------------------------------------------------------
mkdir -p "$TMP/live"
cp "$A/server.crt" "$TMP/live/server.crt"
cp "$A/server.key" "$TMP/live/server.key"
start_server tls --tls-cert "$TMP/live/server.crt" --tls-key "$TMP/live/server.key" \
  --tls-reload-interval 1 --auth-tokens "$A/tokens.txt"
TLS_PID=${PIDS[-1]} TLS_ADDR=$ADDR
TLS_A=(--server "$ADDR" --tls-ca "$A/ca.crt")
DET=(--token-file "$A/detect.token")
ADM=(--token-file "$A/admin.token")

expect_ok "info over TLS" info "$CTL" "${TLS_A[@]}" "${DET[@]}" info
grep -q "reacq-server" "$TMP/info.out" || fail "info over TLS printed: $(cat "$TMP/info.out")"
ok "TLS works: reacqctl --tls-ca info ($(head -n 1 "$TMP/info.out"))"
expect_code "plaintext client against TLS" UNAVAILABLE plain "$CTL" --server "$ADDR" "${DET[@]}" info
ok "a client without the CA (plaintext) fails: $(grep -o 'UNAVAILABLE[^)]*' "$TMP/plain.err" | head -n 1)"
expect_code "client with another CA" UNAVAILABLE wrongca "$CTL" --server "$ADDR" --tls-ca "$B/ca.crt" "${DET[@]}" info
ok "a client trusting another CA fails: $(grep -o 'UNAVAILABLE[^)]*' "$TMP/wrongca.err" | head -n 1)"

expect_code "Teach without a token" UNAUTHENTICATED teach-none \
  "$CTL" "${TLS_A[@]}" teach --image "$BOX" --polygon "$POLY" --name box
ok "Teach without a token: $(cat "$TMP/teach-none.err")"
echo "not-a-listed-token-0123456789" >"$TMP/unknown.token"
expect_code "Teach with an unknown token" UNAUTHENTICATED teach-unknown \
  "$CTL" "${TLS_A[@]}" --token-file "$TMP/unknown.token" teach --image "$BOX" --polygon "$POLY" --name box
ok "Teach with a token not in the file: UNAUTHENTICATED"
expect_code "Teach with a detect token" PERMISSION_DENIED teach-detect \
  "$CTL" "${TLS_A[@]}" "${DET[@]}" teach --image "$BOX" --polygon "$POLY" --name box
ok "Teach with a detect token: $(cat "$TMP/teach-detect.err")"
expect_ok "Teach with an admin token" teach-admin \
  "$CTL" "${TLS_A[@]}" "${ADM[@]}" --json teach --image "$BOX" --polygon "$POLY" --name box
ok "Teach with an admin token (REACQ_TOKEN would do the same): taught box"

expect_code "Detect without a token" UNAUTHENTICATED detect-none "$CTL" "${TLS_A[@]}" detect "$SCENE"
expect_ok "Detect with a detect token" detect "$CTL" "${TLS_A[@]}" "${DET[@]}" detect "$SCENE"
grep -q "box (id 1)" "$TMP/detect.out" || fail "Detect with a detect token found no box: $(cat "$TMP/detect.out")"
ok "Detect works with a detect token: $(cut -c1-110 "$TMP/detect.out")"
REACQ_TOKEN=$(cat "$A/detect.token") run detect-env "$CTL" "${TLS_A[@]}" detect "$SCENE"
[[ $RC -eq 0 ]] && grep -q "box (id 1)" "$TMP/detect-env.out" || fail "Detect with REACQ_TOKEN: $(cat "$TMP/detect-env.err")"
ok "the token from REACQ_TOKEN works too"

for cmd in list "get 1" "query box" info; do
  expect_code "$cmd without a token" UNAUTHENTICATED c-none "$CTL" "${TLS_A[@]}" $cmd
  expect_ok "$cmd with a detect token" c-det "$CTL" "${TLS_A[@]}" "${DET[@]}" $cmd
done
ok "List, Get, Query, ServerInfo: UNAUTHENTICATED without a token, allowed with detect"
expect_code "Watch without a token" UNAUTHENTICATED watch-none "$CTL" "${TLS_A[@]}" watch --count 1
ok "Watch without a token: UNAUTHENTICATED"
"$CTL" "${TLS_A[@]}" "${DET[@]}" watch --camera wcam --count 1 --no-image >"$TMP/watch.out" 2>"$TMP/watch.err" &
WATCH_PID=$!
sleep 1
expect_ok "Detect for the watcher" detect-w "$CTL" "${TLS_A[@]}" "${DET[@]}" detect --camera wcam "$SCENE"
for _ in $(seq 100); do kill -0 $WATCH_PID 2>/dev/null || break; sleep 0.1; done
kill $WATCH_PID 2>/dev/null && fail "Watch with a detect token saw no frame: $(cat "$TMP/watch.err")"
wait $WATCH_PID || fail "Watch with a detect token: $(cat "$TMP/watch.err")"
ok "Watch with a detect token sees the frame: $(head -c 100 "$TMP/watch.out")"
expect_ok "health without a token" health "$CTL" "${TLS_A[@]}" health
ok "health stays open: $(cat "$TMP/health.out")"

for cmd in "rename 1 crate" "delete 1" "register-camera --camera c1 --calibration $TMP/calib.yaml"; do
  expect_code "$cmd without a token" UNAUTHENTICATED c-none "$CTL" "${TLS_A[@]}" $cmd
  expect_code "$cmd with a detect token" PERMISSION_DENIED c-det "$CTL" "${TLS_A[@]}" "${DET[@]}" $cmd
done
expect_ok "register-camera with admin" c-adm "$CTL" "${TLS_A[@]}" "${ADM[@]}" register-camera --camera c1 --calibration "$TMP/calib.yaml"
expect_ok "rename with admin" c-adm "$CTL" "${TLS_A[@]}" "${ADM[@]}" rename 1 crate
ok "Rename, Delete, RegisterCamera: UNAUTHENTICATED without a token, PERMISSION_DENIED with detect, allowed with admin"

expect_ok "reacq-plan over TLS" plan "$PLAN" "${TLS_A[@]}" "${DET[@]}" --json "pick up the crate"
grep -q '"status":"ok"' "$TMP/plan.out" || fail "reacq-plan: $(cat "$TMP/plan.out")"
ok "reacq-plan over TLS with a detect token grounds 'pick up the crate'"
expect_ok "reacq-stream over TLS" stream "$STREAM" "${TLS_A[@]}" "${DET[@]}" --json --quiet "$SCENE"
grep -q '"crate"' "$TMP/stream.out" || fail "reacq-stream found no crate: $(cat "$TMP/stream.out" "$TMP/stream.err")"
ok "reacq-stream over TLS with a detect token detects the crate"
expect_code "reacq-stream without a token" UNAUTHENTICATED stream-none "$STREAM" "${TLS_A[@]}" --quiet "$SCENE"
ok "reacq-stream without a token is refused: UNAUTHENTICATED"
grep -q "$(cat "$A/detect.token")\|$(cat "$A/admin.token")" "$TMP/tls.log" && fail "a token appears in the server's log"
ok "no token appears in the server's log ($(grep -c 'refused' "$TMP/tls.log") refusals logged)"

# ---- token reload (SIGHUP) ----------------------------------------------------------------
cp "$A/tokens.txt" "$TMP/live-tokens.txt"
start_server hup --auth-tokens "$TMP/live-tokens.txt"
HUP_PID=${PIDS[-1]}
expect_ok "detect token before SIGHUP" hup1 "$CTL" --server "$ADDR" "${DET[@]}" list
NEW_DETECT=$(openssl rand -hex 32)
printf 'admin %s\ndetect %s\n' "$(cat "$A/admin.token")" "$NEW_DETECT" >"$TMP/live-tokens.txt"
kill -HUP "$HUP_PID"
for _ in $(seq 50); do grep -q "tokens replaced" "$TMP/hup.log" && break; sleep 0.1; done
expect_code "old detect token after SIGHUP" UNAUTHENTICATED hup2 "$CTL" --server "$ADDR" "${DET[@]}" list
echo "$NEW_DETECT" >"$TMP/new-detect.token"
expect_ok "new detect token after SIGHUP" hup3 "$CTL" --server "$ADDR" --token-file "$TMP/new-detect.token" list
echo "detect short" >"$TMP/live-tokens.txt"
kill -HUP "$HUP_PID"
for _ in $(seq 50); do grep -q "not reloaded" "$TMP/hup.log" && break; sleep 0.1; done
grep -q "not reloaded.*live-tokens.txt:1" "$TMP/hup.log" || fail "a bad token file on SIGHUP is not reported"
expect_ok "new detect token after a bad SIGHUP" hup4 "$CTL" --server "$ADDR" --token-file "$TMP/new-detect.token" list
kill -0 "$HUP_PID" 2>/dev/null || fail "the server died on SIGHUP"
ok "SIGHUP reloads the token file (old token refused, new one accepted); a bad file keeps the old tokens"

# ---- certificate reload --------------------------------------------------------------------
cp "$B/server.crt" "$TMP/live/server.crt.new"
cp "$B/server.key" "$TMP/live/server.key.new"
mv "$TMP/live/server.key.new" "$TMP/live/server.key"
mv "$TMP/live/server.crt.new" "$TMP/live/server.crt"
T0=$(date +%s%N)
RELOADED=0
for _ in $(seq 30); do
  run reload "$CTL" --server "$TLS_ADDR" --tls-ca "$B/ca.crt" "${DET[@]}" --timeout 5 info
  [[ $RC -eq 0 ]] && { RELOADED=1; break; }
  sleep 0.5
done
T1=$(date +%s%N)
[[ $RELOADED -eq 1 ]] || fail "the server did not serve the replaced certificate within 15 s: $(cat "$TMP/reload.err")"
kill -0 "$TLS_PID" 2>/dev/null || fail "the server died during the reload"
expect_code "CA A after the reload" UNAVAILABLE reload-old "$CTL" --server "$TLS_ADDR" --tls-ca "$A/ca.crt" "${DET[@]}" info
ok "certificate reload without restart: CA B accepted after $(((T1 - T0) / 1000000)) ms, CA A refused (same server, pid $TLS_PID)"

# ---- mutual TLS ----------------------------------------------------------------------------
start_server mtls --tls-cert "$A/server.crt" --tls-key "$A/server.key" --tls-client-ca "$A/ca.crt"
expect_code "mTLS without a client certificate" UNAVAILABLE mtls-none "$CTL" --server "$ADDR" --tls-ca "$A/ca.crt" info
ok "mTLS: a client without a certificate is refused"
expect_code "mTLS with a certificate of another CA" UNAVAILABLE mtls-b \
  "$CTL" --server "$ADDR" --tls-ca "$A/ca.crt" --tls-cert "$B/client.crt" --tls-key "$B/client.key" info
ok "mTLS: a client certificate of another CA is refused"
expect_ok "mTLS with a client certificate" mtls-a \
  "$CTL" --server "$ADDR" --tls-ca "$A/ca.crt" --tls-cert "$A/client.crt" --tls-key "$A/client.key" info
ok "mTLS: a client certificate of the CA is accepted"

# ---- the tablet against the TLS server: its own admin token; Origin check ------------------
start_server tab --tls-cert "$A/server.crt" --tls-key "$A/server.key" --auth-tokens "$A/tokens.txt"
echo "tablet-login-$(openssl rand -hex 12)" >"$TMP/login.token"
"$TABLET" --server "$ADDR" --tls-ca "$A/ca.crt" --token-file "$A/admin.token" --listen 127.0.0.1:0 \
  --https-cert "$A/server.crt" --https-key "$A/server.key" --login-token-file "$TMP/login.token" \
  >"$TMP/tablet.log" 2>&1 &
PIDS+=($!)
URL=
for _ in $(seq 100); do
  URL=$(grep -o 'https://[0-9.:]*/' "$TMP/tablet.log" | head -n 1 || true)
  [[ -n $URL ]] && break
  sleep 0.1
done
[[ -n $URL ]] || fail "reacq-tablet did not start"
CURL=(curl -s --max-time 20 --cacert "$A/ca.crt" -c "$TMP/jar" -b "$TMP/jar" -o "$TMP/curl.out" -w '%{http_code}')
HOSTPORT=${URL#https://}; HOSTPORT=${HOSTPORT%/}
code=$("${CURL[@]}" -X POST "${URL}api/login" -H 'Content-Type: application/json' \
  -H "Origin: https://$HOSTPORT" -d "{\"token\":\"$(cat "$TMP/login.token")\"}")
[[ $code == 200 ]] || fail "tablet login: HTTP $code $(cat "$TMP/curl.out")"
CSRF=$(grep -o '"csrf":"[0-9a-f]*"' "$TMP/curl.out" | cut -d'"' -f4)
[[ -n $CSRF ]] || fail "tablet login: no csrf in $(cat "$TMP/curl.out")"
code=$("${CURL[@]}" -X POST "${URL}api/objects/1/rename" -H 'Content-Type: application/json' \
  -H "X-CSRF-Token: $CSRF" -H "Origin: https://evil.example" -d '{"name":"evil"}')
[[ $code == 403 ]] || fail "a rename with another Origin: HTTP $code $(cat "$TMP/curl.out")"
code=$("${CURL[@]}" -X POST "${URL}api/objects/1/rename" -H 'Content-Type: text/plain' \
  -H "X-CSRF-Token: $CSRF" -H "Origin: https://$HOSTPORT" -d '{"name":"evil"}')
[[ $code == 415 ]] || fail "a rename as text/plain: HTTP $code $(cat "$TMP/curl.out")"
code=$("${CURL[@]}" -X POST "${URL}api/objects/1/rename" -H 'Content-Type: application/json' \
  -H "X-CSRF-Token: wrong" -H "Origin: https://$HOSTPORT" -d '{"name":"evil"}')
[[ $code == 403 ]] || fail "a rename with a wrong CSRF token: HTTP $code $(cat "$TMP/curl.out")"
code=$("${CURL[@]}" -X POST "${URL}api/objects/1/rename" -H 'Content-Type: application/json' \
  -H "X-CSRF-Token: $CSRF" -H "Origin: https://$HOSTPORT" -d '{"name":"fine"}')
# Object 1 does not exist on this server: NOT_FOUND from the server means the call passed the
# gateway's checks and the server accepted the gateway's admin token.
[[ $code == 404 ]] && grep -q NOT_FOUND "$TMP/curl.out" || fail "a proper rename: HTTP $code $(cat "$TMP/curl.out")"
ok "tablet: another Origin 403, text/plain 415, wrong CSRF 403; a same-origin JSON call with CSRF reaches the server with the gateway's admin token"

echo "$N passed, 0 failed"
