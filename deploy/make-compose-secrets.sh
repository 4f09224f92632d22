#!/usr/bin/env bash
# Makes the secrets directory that deploy/compose.yaml mounts (REACQ_SECRETS), from a development
# set of scripts/make-dev-certs.sh: DIR/tls/{tls.crt,tls.key,ca.crt} (a server certificate for
# reacq-1, reacq-2, reacq-3, tablet, localhost and 127.0.0.1) and DIR/auth/{tokens.txt,
# admin.token,detect.token,tablet-login.token}, owned by uid 10001 (the image's user) when run as
# root, so that the containers can read the key and the tokens and nobody else can.
#   deploy/make-compose-secrets.sh DIR
# For a trial and the tests; a fleet uses certificates from its own CA.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:?usage: deploy/make-compose-secrets.sh DIR}
if [[ -e $out/tls/tls.key ]]; then
  echo "make-compose-secrets: $out already holds secrets (remove it first)" >&2
  exit 1
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$here/../scripts/make-dev-certs.sh" --out "$tmp/certs" \
  --san "DNS:reacq-1,DNS:reacq-2,DNS:reacq-3,DNS:tablet" >/dev/null
umask 077
mkdir -p "$out/tls" "$out/auth"
cp "$tmp/certs/server.crt" "$out/tls/tls.crt"
cp "$tmp/certs/server.key" "$out/tls/tls.key"
cp "$tmp/certs/ca.crt" "$out/tls/ca.crt"
cp "$tmp/certs/tokens.txt" "$tmp/certs/admin.token" "$tmp/certs/detect.token" "$out/auth/"
openssl rand -hex 16 >"$out/auth/tablet-login.token"
chmod 0644 "$out/tls/tls.crt" "$out/tls/ca.crt"
chmod 0755 "$out/tls" "$out/auth"
if [[ $(id -u) -eq 0 ]]; then chown -R 10001 "$out/tls" "$out/auth"; fi
echo "make-compose-secrets: $out/tls (certificate, key, CA) and $out/auth (tokens)"
