#!/usr/bin/env bash
# The tablet in a real browser (ctest label `browser`): makes certificates and tokens
# (scripts/make-dev-certs.sh), starts reacq-server with TLS and tokens (temporary database, free
# port), a reacq-stream on real frames (looping, detect token), and reacq-tablet over HTTPS (its
# own admin token, a login token), then drives the page in Debian's headless chromium with
# playwright-core (tests/client/browser/tablet.test.mjs). Chromium trusts exactly the gateway's
# certificate (its public key pinned with --ignore-certificate-errors-spki-list).
#   browser_test.sh BUILD_DIR SOURCE_DIR DATA_DIR
# Exits 77 (ctest: skipped) when chromium or node is absent; prints the screenshots' paths.
set -euo pipefail
BUILD=$1 SRC=$2 DATA=$3
CHROMIUM=${CHROMIUM:-/usr/bin/chromium}
skip() { echo "SKIP: $*"; exit 77; }
[[ -x $CHROMIUM ]] || skip "no chromium at $CHROMIUM (scripts/install-deps.sh --browser installs it)"
command -v node >/dev/null || skip "no node (scripts/install-deps.sh --browser installs it)"
command -v npm >/dev/null || skip "no npm (scripts/install-deps.sh --browser installs it)"
for bin in server/reacq-server client/stream/reacq-stream client/tablet/reacq-tablet; do
  [[ -x $BUILD/$bin ]] || { echo "FAIL: $BUILD/$bin is not built"; exit 1; }
done

# playwright-core from the lock file, installed in the build tree (not the source tree).
NODE_DIR=$BUILD/tests/client/browser
mkdir -p "$NODE_DIR"
cp -p "$SRC/tests/client/browser/package.json" "$SRC/tests/client/browser/package-lock.json" \
   "$SRC/tests/client/browser/tablet.test.mjs" "$NODE_DIR/"
if [[ ! -f $NODE_DIR/node_modules/playwright-core/package.json ||
      $NODE_DIR/package-lock.json -nt $NODE_DIR/node_modules/.reacq-installed ]]; then
  echo "installing playwright-core (npm ci) in $NODE_DIR"
  (cd "$NODE_DIR" && npm ci --no-audit --no-fund --loglevel=error) ||
    { echo "FAIL: npm ci of playwright-core failed"; exit 1; }
  touch "$NODE_DIR/node_modules/.reacq-installed"
fi

TMP=$(mktemp -d /tmp/reacq-browser.XXXXXX)
PIDS=()
cleanup() {
  local pid
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
  rm -rf "$TMP"
}
trap cleanup EXIT
show_logs() {
  local f
  for f in "$TMP"/*.log; do echo "---- $(basename "$f")"; tail -n 30 "$f"; done
}

# Real frames: the graffiti wall of oxford_graf (views 1-3), else the repository's sample.
if [[ -d $DATA/sequences/oxford_graf/frames ]]; then
  FRAMES="$DATA/sequences/oxford_graf/frames/00000[1-3].jpg"
else
  FRAMES="$SRC/samples/box_in_scene.png"
  echo "note: $DATA/sequences/oxford_graf is absent; streaming $FRAMES"
fi

CERTS=$TMP/certs
"$SRC/scripts/make-dev-certs.sh" --out "$CERTS" >/dev/null
echo "tablet-login-$(openssl rand -hex 12)" >"$TMP/login.token"
SPKI=$(openssl x509 -in "$CERTS/server.crt" -pubkey -noout | openssl pkey -pubin -outform der |
       openssl dgst -sha256 -binary | base64)

"$BUILD/server/reacq-server" --listen 127.0.0.1:0 --port-file "$TMP/port" --db "$TMP/objects.db" \
  --tls-cert "$CERTS/server.crt" --tls-key "$CERTS/server.key" --auth-tokens "$CERTS/tokens.txt" \
  >"$TMP/server.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 300); do [[ -s $TMP/port ]] && break; sleep 0.1; done
[[ -s $TMP/port ]] || { echo "FAIL: reacq-server did not start"; show_logs; exit 1; }
SERVER=127.0.0.1:$(cat "$TMP/port")

"$BUILD/client/stream/reacq-stream" --server "$SERVER" --camera-id tablet --fps 3 --loop --quiet \
  --tls-ca "$CERTS/ca.crt" --token-file "$CERTS/detect.token" \
  "$FRAMES" >"$TMP/stream.log" 2>&1 &
PIDS+=($!)
"$BUILD/client/tablet/reacq-tablet" --server "$SERVER" --listen 127.0.0.1:0 --camera-id tablet \
  --tls-ca "$CERTS/ca.crt" --token-file "$CERTS/admin.token" \
  --https-cert "$CERTS/server.crt" --https-key "$CERTS/server.key" \
  --login-token-file "$TMP/login.token" --max-body-bytes 1048576 \
  >"$TMP/tablet.log" 2>&1 &
PIDS+=($!)
URL=
for _ in $(seq 300); do
  URL=$(grep -o 'https://[0-9.:]*/' "$TMP/tablet.log" | head -n 1 || true)
  [[ -n $URL ]] && break
  sleep 0.1
done
[[ -n $URL ]] || { echo "FAIL: reacq-tablet did not start"; show_logs; exit 1; }
echo "server $SERVER, tablet $URL, frames $FRAMES"

SHOTS=$BUILD/tests/client/screenshots
if ! CHROMIUM=$CHROMIUM SPKI=$SPKI LOGIN_TOKEN=$(cat "$TMP/login.token") \
     node "$NODE_DIR/tablet.test.mjs" "$URL" "$SHOTS"; then
  show_logs
  exit 1
fi
