#!/usr/bin/env bash
# A throwaway PostgreSQL cluster for the tests: initdb and pg_ctl (as the `postgres` user when run
# as root), in a temporary directory, on a free port, listening on loopback only.
#   tests/pg/start-pg.sh start DIR    install Debian's postgresql if missing, initdb DIR/data,
#                                     start; writes DIR/env (REACQ_TEST_PG_URI, ...) to source
#   tests/pg/start-pg.sh stop DIR     stop the cluster and remove DIR
#   tests/pg/start-pg.sh halt DIR     stop the server only (the data stays: a PostgreSQL outage)
#   tests/pg/start-pg.sh resume DIR   start it again on the same port
# With REACQ_PG_SSL_DIR=DIR (server.crt, server.key, e.g. from scripts/make-dev-certs.sh), start
# serves TLS only (ssl=on; pg_hba: hostssl, plain TCP rejected).
# Exit 0 on success; non-zero (with a message on stderr) when PostgreSQL cannot be installed or
# started, so that the caller can let the tests skip.
set -euo pipefail

cmd=${1:-}
dir=${2:-}
if [[ -z "$cmd" || -z "$dir" ]]; then
  echo "usage: $0 start|stop|halt|resume DIR" >&2
  exit 2
fi

find_bin() {
  local d
  for d in /usr/lib/postgresql/*/bin; do
    if [[ -x "$d/initdb" && -x "$d/pg_ctl" ]]; then
      echo "$d"
      return 0
    fi
  done
  command -v initdb >/dev/null 2>&1 && dirname "$(command -v initdb)" && return 0
  return 1
}

# Runs a PostgreSQL tool as the cluster's owner (postgres refuses to run as root).
as_owner() {
  if [[ $(id -u) -eq 0 ]]; then
    runuser -u postgres -- "$@"
  else
    "$@"
  fi
}

pg_ctl_start() {
  local bin=$1 port ssl=""
  port=$(cat "$dir/port")
  if [[ -f $dir/ssl/server.crt ]]; then
    ssl="-c ssl=on -c ssl_cert_file=$dir/ssl/server.crt -c ssl_key_file=$dir/ssl/server.key"
  fi
  as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/postgres.log" -w -t 30 \
    -o "-p $port -k $dir/sock -c listen_addresses=127.0.0.1 $ssl" start >/dev/null
}

case "$cmd" in
  start)
    if ! bin=$(find_bin); then
      echo "start-pg: PostgreSQL is missing; installing Debian's postgresql" >&2
      SUDO=""
      if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
      export DEBIAN_FRONTEND=noninteractive
      if ! { $SUDO apt-get update -qq && \
             $SUDO apt-get install -y -qq --no-install-recommends postgresql; } >&2; then
        echo "start-pg: cannot install postgresql" >&2
        exit 1
      fi
      # Debian's package creates and starts a cluster of its own on 5432; the tests use theirs.
      bin=$(find_bin) || { echo "start-pg: no initdb after installing" >&2; exit 1; }
    fi
    mkdir -p "$dir/sock"
    if [[ -n ${REACQ_PG_SSL_DIR:-} ]]; then
      mkdir -p "$dir/ssl"
      cp "$REACQ_PG_SSL_DIR/server.crt" "$REACQ_PG_SSL_DIR/server.key" "$dir/ssl/"
      chmod 0600 "$dir/ssl/server.key"
    fi
    if [[ $(id -u) -eq 0 ]]; then
      id postgres >/dev/null 2>&1 || { echo "start-pg: no postgres user" >&2; exit 1; }
      chown -R postgres: "$dir"
    fi
    if ! as_owner "$bin/initdb" -D "$dir/data" -U postgres -A trust -E UTF8 --locale=C.UTF-8 \
         --no-instructions >"$dir/initdb.log" 2>&1; then
      echo "start-pg: initdb failed:" >&2
      cat "$dir/initdb.log" >&2
      exit 1
    fi
    if [[ -d $dir/ssl ]]; then
      # TLS only over TCP: the socket for the tests' own administration stays.
      { echo "local all all trust"; echo "hostssl all all 127.0.0.1/32 trust"
        echo "host all all 127.0.0.1/32 reject"; } >"$dir/data/pg_hba.conf"
    fi
    port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    echo "$port" >"$dir/port"
    if ! pg_ctl_start "$bin"; then
      echo "start-pg: the server did not start:" >&2
      tail -20 "$dir/postgres.log" >&2 || true
      exit 1
    fi
    cat >"$dir/env" <<ENV
export REACQ_TEST_PG_URI=postgresql://postgres@127.0.0.1:$port/postgres
export REACQ_TEST_PG_DIR=$dir
ENV
    echo "start-pg: PostgreSQL $("$bin/postgres" --version | awk '{print $3}') on 127.0.0.1:$port ($dir)"
    ;;
  stop)
    if bin=$(find_bin) && [[ -d "$dir/data" ]]; then
      as_owner "$bin/pg_ctl" -D "$dir/data" -m immediate -w stop >/dev/null 2>&1 || true
    fi
    rm -rf "$dir"
    ;;
  halt)
    bin=$(find_bin)
    as_owner "$bin/pg_ctl" -D "$dir/data" -m fast -w stop >/dev/null
    ;;
  resume)
    bin=$(find_bin)
    pg_ctl_start "$bin"
    ;;
  *)
    echo "start-pg: unknown command $cmd" >&2
    exit 2
    ;;
esac
