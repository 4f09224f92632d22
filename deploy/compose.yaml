# PostgreSQL and two reacq-servers on it: what one is taught, the other finds.
#
#   podman compose -f deploy/compose.yaml up --build      (or: docker compose ...)
#   reacqctl --server 127.0.0.1:50051 teach ...   then   reacqctl --server 127.0.0.1:50052 list
#
# The password below is for a local trial only: put real ones in a secrets file (see
# deploy/README.md).
name: reacq-fleet

services:
  postgres:
    image: docker.io/library/postgres:15
    environment:
      POSTGRES_USER: reacq
      POSTGRES_PASSWORD: change-me
      POSTGRES_DB: reacq
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "reacq", "-d", "reacq"]
      interval: 5s
      timeout: 3s
      retries: 10

  reacq-a: &reacq
    build:
      context: ..
      dockerfile: deploy/Containerfile
    image: localhost/reacq-server:latest
    # The server waits for PostgreSQL itself (retries with backoff, NOT_SERVING meanwhile), so
    # it need not wait for the healthcheck; it is only ordered after it.
    depends_on:
      - postgres
    environment:
      PGPASSWORD: change-me
    command: ["--db", "postgresql://reacq@postgres:5432/reacq"]
    ports:
      - "127.0.0.1:50051:50051"
    healthcheck:
      # GetServerInfo answers only once the objects are loaded.
      test: ["CMD", "reacqctl", "--server", "127.0.0.1:50051", "info"]
      interval: 10s
      timeout: 5s
      retries: 3
    restart: on-failure

  reacq-b:
    <<: *reacq
    ports:
      - "127.0.0.1:50052:50051"

volumes:
  pgdata:
