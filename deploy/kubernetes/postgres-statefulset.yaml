# A single PostgreSQL for the fleet. In production prefer a managed instance (or an operator with
# replication and backups): delete this file and point the Secret's uri at it; reacq-server only
# needs a database it may create its tables in (schema version checked on start).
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
      securityContext:
        fsGroup: 999  # the image's postgres group
      volumes:
        - name: tls
          secret:
            secretName: reacq-postgres-tls
            defaultMode: 0640
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
