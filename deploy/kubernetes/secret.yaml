# The Secrets of reacq-server.yaml. Replace every value; creating them with kubectl is better
# than committing them:
#   kubectl create secret generic reacq-db --from-literal=uri=postgresql://reacq_serving@... \
#     --from-literal=password=... --from-literal=owner-uri=postgresql://reacq@... \
#     --from-literal=owner-password=...
#   kubectl create secret generic reacq-tls --from-file=tls.crt=server.crt \
#     --from-file=tls.key=server.key --from-file=ca.crt=ca.crt
#   kubectl create secret generic reacq-auth --from-file=tokens.txt=tokens.txt
#   kubectl create secret generic reacq-postgres-tls --from-file=tls.crt=pg.crt \
#     --from-file=tls.key=pg.key --from-file=ca.crt=ca.crt    (PostgreSQL's, naming reacq-postgres)
# (or cert-manager, whose Certificate Secrets have the same three keys). The server certificate
# must name reacq-server (the probes verify that name) and the names clients use, e.g.
# reacq-server.NAMESPACE.svc. scripts/make-dev-certs.sh --san DNS:reacq-server,... makes a
# development set, tokens.txt included.
#
# The database connections: the serving role's URI (no password in it) and password, which
# libpq reads from PGPASSWORD, and the owner's, for reacq-server --migrate (the Deployment's
# init container): the serving role reacq_serving has DML rights only (made by
# postgres-statefulset.yaml's init script), the owner creates and migrates the schema. sslmode=verify-full: TLS, the database's certificate checked against the CA in
# the Secret reacq-postgres-tls (mounted at /etc/reacq-pg-tls) and its name against the host
# (tests/pg/pg_tls_test.sh runs this form against a PostgreSQL with ssl=on).
apiVersion: v1
kind: Secret
metadata:
  name: reacq-db
  labels:
    app.kubernetes.io/part-of: reacq
type: Opaque
stringData:
  uri: postgresql://reacq_serving@reacq-postgres:5432/reacq?sslmode=verify-full&sslrootcert=/etc/reacq-pg-tls/ca.crt
  password: change-me
  owner-uri: postgresql://reacq@reacq-postgres:5432/reacq?sslmode=verify-full&sslrootcert=/etc/reacq-pg-tls/ca.crt
  owner-password: change-me-too
---
# The tokens reacq-server requires (--auth-tokens): lines "admin TOKEN" (Teach, Rename, Delete,
# RegisterCamera) or "detect TOKEN" (the other calls). Re-read on SIGHUP.
apiVersion: v1
kind: Secret
metadata:
  name: reacq-auth
  labels:
    app.kubernetes.io/part-of: reacq
type: Opaque
stringData:
  tokens.txt: |
    admin REPLACE-WITH-A-RANDOM-ADMIN-TOKEN
    detect REPLACE-WITH-A-RANDOM-DETECT-TOKEN
