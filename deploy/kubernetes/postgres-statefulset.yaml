# A single PostgreSQL for the fleet. In production prefer a managed instance (or an operator with
# replication and backups): delete this file and point the Secret's uri at it; reacq-server only
# needs the roles of the init script below: the owner (POSTGRES_USER, who runs reacq-server
# --migrate) and reacq_serving (DML only).
apiVersion: v1
kind: Service
metadata:
  name: reacq-postgres
  labels:
    app.kubernetes.io/name: reacq-postgres
    app.kubernetes.io/part-of: reacq
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: reacq-postgres
  ports:
    - name: postgres
      port: 5432
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: reacq-postgres
  labels:
    app.kubernetes.io/name: reacq-postgres
    app.kubernetes.io/part-of: reacq
spec:
  serviceName: reacq-postgres
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: reacq-postgres
  template:
    metadata:
      labels:
        app.kubernetes.io/name: reacq-postgres
    spec:
      containers:
        - name: postgres
          image: docker.io/library/postgres:15.10  # pinned (a digest once mirrored: IMAGE@sha256:...)
          # TLS (the servers connect with sslmode=verify-full): the Secret reacq-postgres-tls,
          # whose certificate names reacq-postgres. The key is root's, group-readable (0640 with
          # fsGroup), which PostgreSQL accepts.
          args: ["-c", "ssl=on", "-c", "ssl_cert_file=/etc/postgres-tls/tls.crt",
                 "-c", "ssl_key_file=/etc/postgres-tls/tls.key"]
          env:
            - name: POSTGRES_USER
              value: reacq
            - name: POSTGRES_DB
              value: reacq
            - name: POSTGRES_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: reacq-db
                  key: password
            - name: PGDATA
              value: /var/lib/postgresql/data/pgdata
            # The serving role's password, for the init script below.
            - name: REACQ_SERVING_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: reacq-db
                  key: password
          ports:
            - name: postgres
              containerPort: 5432
          readinessProbe:
            exec:
              command: ["pg_isready", "-U", "reacq", "-d", "reacq"]
            periodSeconds: 5
          volumeMounts:
            - name: data
              mountPath: /var/lib/postgresql/data
            - name: tls
              mountPath: /etc/postgres-tls
              readOnly: true
            - name: init
              mountPath: /docker-entrypoint-initdb.d
              readOnly: true
      securityContext:
        fsGroup: 999  # the image's postgres group
      volumes:
        - name: tls
          secret:
            secretName: reacq-postgres-tls
            defaultMode: 0640
        - name: init
          configMap:
            name: reacq-postgres-init
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
---
# Run once, when the data directory is first initialised (the image's /docker-entrypoint-initdb.d):
# the serving role, with DML rights on what the owner creates later (reacq-server --migrate).
# The same grants are what tests/pg's MigrateAsTheOwnerThenServeAsARoleWithoutDdlRights gives.
apiVersion: v1
kind: ConfigMap
metadata:
  name: reacq-postgres-init
  labels:
    app.kubernetes.io/part-of: reacq
data:
  10-reacq-serving-role.sh: |
    #!/bin/sh
    set -e
    psql -v ON_ERROR_STOP=1 -v pw="$REACQ_SERVING_PASSWORD" -v owner="$POSTGRES_USER" \
      --username "$POSTGRES_USER" --dbname "$POSTGRES_DB" <<'SQL'
    CREATE ROLE reacq_serving LOGIN PASSWORD :'pw';
    ALTER DEFAULT PRIVILEGES FOR ROLE :"owner" IN SCHEMA public
      GRANT SELECT, INSERT, UPDATE, DELETE ON TABLES TO reacq_serving;
    ALTER DEFAULT PRIVILEGES FOR ROLE :"owner" IN SCHEMA public
      GRANT USAGE, SELECT ON SEQUENCES TO reacq_serving;
    SQL
