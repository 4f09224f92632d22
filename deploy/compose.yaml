# PostgreSQL, three reacq-servers on it and the tablet gateway, with TLS and tokens: what one
# server is taught, the others find. Run by the container test (tests/container, ctest label
# `container`) with podman-compose.
#
#   scripts/build-image.sh --postgres          (localhost/reacq-server:dev, localhost/reacq-postgres:15)
#   deploy/make-compose-secrets.sh deploy/reacq-secrets
#   podman-compose -f deploy/compose.yaml up -d      (or: docker compose ...)
#   reacqctl --server 127.0.0.1:50051 --tls-ca deploy/reacq-secrets/tls/ca.crt \
#     --token-file deploy/reacq-secrets/auth/admin.token teach ...
#   reacqctl --server 127.0.0.1:50053 --tls-ca ... --token-file .../detect.token list
#   tablet: https://127.0.0.1:8443/ (login token in deploy/reacq-secrets/auth/tablet-login.token)
#
# REACQ_SECRETS (default ./reacq-secrets, beside this file) holds tls/ (tls.crt, tls.key, ca.crt:
# the servers' certificate names reacq-1..3 and tablet) and auth/ (tokens.txt for the servers,
# admin.token for the tablet, tablet-login.token), readable by uid 10001. The images, the host
# ports and the database password can be set in the environment (below). The password default
# is for a local trial only: put a real one in REACQ_PG_PASSWORD.
name: reacq-fleet

services:
  postgres:
    # The official image, or Debian's PostgreSQL 15 with the same environment where no registry
    # is reachable (REACQ_POSTGRES_IMAGE=localhost/reacq-postgres:15, deploy/postgres/).
    image: ${REACQ_POSTGRES_IMAGE:-docker.io/library/postgres:15.10}
    environment:
      POSTGRES_USER: reacq
      POSTGRES_PASSWORD: ${REACQ_PG_PASSWORD:-change-me}
      POSTGRES_DB: reacq
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "reacq", "-d", "reacq"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: on-failure

  reacq-1: &reacq
    build:
      context: ..
      dockerfile: deploy/Containerfile
    image: ${REACQ_IMAGE:-localhost/reacq-server:dev}
    # The server waits for PostgreSQL itself (retries with backoff, NOT_SERVING meanwhile), so
    # it need not wait for the healthcheck; it is only ordered after it.
    depends_on:
      - postgres
    environment:
      PGPASSWORD: ${REACQ_PG_PASSWORD:-change-me}
    # The entry adds --listen 0.0.0.0:50051 and TLS from /etc/reacq-tls (deploy/Containerfile).
    # Two workers each (docs/MEMORY.md: the memory bound counts them; 0 would be one per core of
    # the machine, for each of the three). Metrics on 9464 inside the compose network: plain
    # HTTP without authentication, so allowed explicitly (--metrics-allow-network, issue 32).
    command: ["--auth-tokens", "/etc/reacq-auth/tokens.txt", "--workers", "2",
              "--metrics-listen", "0.0.0.0:9464", "--metrics-allow-network",
              "--db", "postgresql://reacq@postgres:5432/reacq"]
    volumes:
      - ${REACQ_SECRETS:-./reacq-secrets}/tls:/etc/reacq-tls:ro
      - ${REACQ_SECRETS:-./reacq-secrets}/auth:/etc/reacq-auth:ro
    ports:
      - "127.0.0.1:${REACQ_PORT_1:-50051}:50051"
    # Below podman's default limits, which some hosts' hard limits refuse.
    ulimits:
      nofile:
        soft: 16384
        hard: 16384
      nproc: 8192
    healthcheck:
      # grpc.health.v1 over TLS (the health service needs no token): SERVING once loaded.
      test: ["CMD", "reacqctl", "--server", "127.0.0.1:50051", "--tls-ca", "/etc/reacq-tls/ca.crt",
             "--tls-server-name", "localhost", "health"]
      interval: 10s
      timeout: 5s
      retries: 3
    restart: on-failure

  reacq-2:
    <<: *reacq
    ports:
      - "127.0.0.1:${REACQ_PORT_2:-50052}:50051"

  reacq-3:
    <<: *reacq
    ports:
      - "127.0.0.1:${REACQ_PORT_3:-50053}:50051"

  tablet:
    image: ${REACQ_IMAGE:-localhost/reacq-server:dev}
    depends_on:
      - reacq-1
    # The gateway talks to one server (TLS, its own admin token) and serves HTTPS.
    entrypoint: ["/usr/local/bin/reacq-tablet"]
    command: ["--server", "reacq-2:50051", "--tls-ca", "/etc/reacq-tls/ca.crt",
              "--token-file", "/etc/reacq-auth/admin.token",
              "--listen", "0.0.0.0:8443",
              "--https-cert", "/etc/reacq-tls/tls.crt", "--https-key", "/etc/reacq-tls/tls.key",
              "--login-token-file", "/etc/reacq-auth/tablet-login.token"]
    volumes:
      - ${REACQ_SECRETS:-./reacq-secrets}/tls:/etc/reacq-tls:ro
      - ${REACQ_SECRETS:-./reacq-secrets}/auth:/etc/reacq-auth:ro
    ports:
      - "127.0.0.1:${REACQ_TABLET_PORT:-8443}:8443"
    ulimits:
      nofile:
        soft: 16384
        hard: 16384
      nproc: 8192
    restart: on-failure

volumes:
  pgdata:
