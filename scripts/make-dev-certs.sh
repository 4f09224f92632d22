#!/usr/bin/env bash
# Makes a development set of TLS files and tokens with Debian's openssl:
#   DIR/ca.crt ca.key           a local certificate authority (keep ca.key private)
#   DIR/server.crt server.key   reacq-server's certificate, signed by the CA, for localhost,
#                               127.0.0.1 and ::1 (plus --san names)
#   DIR/client.crt client.key   a client certificate signed by the CA (mutual TLS)
#   DIR/tokens.txt              a token file for reacq-server --auth-tokens (one admin, one
#                               detect token, random)
#   DIR/admin.token detect.token  the same tokens, one per file, for clients' --token-file
#
#   scripts/make-dev-certs.sh [--out DIR] [--san LIST] [--days N] [--force]
#     --out DIR    where to write (default ./reacq-certs)
#     --san LIST   more subjectAltNames of the server certificate, openssl syntax, e.g.
#                  "DNS:robot-base.local,IP:192.168.1.20"
#     --days N     validity (default 825)
#     --force      overwrite existing files
# For development and tests; a fleet should use certificates from its own CA.
set -euo pipefail
OUT=./reacq-certs SAN_EXTRA= DAYS=825 FORCE=0
while (($#)); do
  case $1 in
    --out) OUT=$2; shift 2 ;;
    --san) SAN_EXTRA=$2; shift 2 ;;
    --days) DAYS=$2; shift 2 ;;
    --force) FORCE=1; shift ;;
    -h|--help) sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "make-dev-certs: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
command -v openssl >/dev/null || { echo "make-dev-certs: openssl is missing (apt-get install openssl)" >&2; exit 1; }
[[ $DAYS =~ ^[0-9]+$ && $DAYS -gt 0 ]] || { echo "make-dev-certs: --days needs a positive integer" >&2; exit 2; }
mkdir -p "$OUT"
if [[ $FORCE -eq 0 && -e $OUT/ca.crt ]]; then
  echo "make-dev-certs: $OUT/ca.crt exists (use --force to overwrite)" >&2
  exit 1
fi
umask 077
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
SAN="DNS:localhost,IP:127.0.0.1,IP:::1${SAN_EXTRA:+,$SAN_EXTRA}"
EC=(-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes)

openssl req -x509 -new "${EC[@]}" -keyout "$OUT/ca.key" -out "$OUT/ca.crt" -days "$DAYS" \
  -subj "/CN=Reacq development CA $(date -u +%Y%m%dT%H%M%S)-$RANDOM" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  2>"$TMP/log" || { cat "$TMP/log" >&2; exit 1; }

issue() {  # issue NAME CN EXTENDED_KEY_USAGE [SAN]
  local name=$1 cn=$2 eku=$3 san=${4:-}
  openssl req -new "${EC[@]}" -keyout "$OUT/$name.key" -out "$TMP/$name.csr" -subj "/CN=$cn" \
    2>"$TMP/log" || { cat "$TMP/log" >&2; exit 1; }
  {
    echo "basicConstraints=CA:FALSE"
    echo "keyUsage=critical,digitalSignature,keyEncipherment"
    echo "extendedKeyUsage=$eku"
    [[ -n $san ]] && echo "subjectAltName=$san"
  } >"$TMP/$name.ext"
  openssl x509 -req -in "$TMP/$name.csr" -CA "$OUT/ca.crt" -CAkey "$OUT/ca.key" \
    -set_serial "0x$(openssl rand -hex 16)" -days "$DAYS" -extfile "$TMP/$name.ext" \
    -out "$OUT/$name.crt" 2>"$TMP/log" || { cat "$TMP/log" >&2; exit 1; }
}
issue server localhost serverAuth "$SAN"
issue client reacq-client clientAuth

ADMIN=$(openssl rand -hex 32)
DETECT=$(openssl rand -hex 32)
{
  echo "# reacq-server --auth-tokens: 'scope token' per line (scope detect or admin)"
  echo "admin $ADMIN"
  echo "detect $DETECT"
} >"$OUT/tokens.txt"
echo "$ADMIN" >"$OUT/admin.token"
echo "$DETECT" >"$OUT/detect.token"
chmod 644 "$OUT/ca.crt" "$OUT/server.crt" "$OUT/client.crt"
echo "make-dev-certs: wrote $OUT/{ca,server,client}.{crt,key}, tokens.txt, admin.token, detect.token"
echo "  server SAN: $SAN"
