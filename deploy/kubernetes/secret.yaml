# The database connection: the URI (no password in it) and the password, which libpq reads from
# PGPASSWORD. reacq-server has no API tokens of its own today (no authentication on the gRPC
# port: keep the Service inside the cluster, or put a proxy with TLS and tokens in front);
# a proxy's tokens would go in a Secret like this one.
# Replace the values (kubectl create secret generic reacq-db --from-literal=... is better than
# committing them).
apiVersion: v1
kind: Secret
metadata:
  name: reacq-db
  labels:
    app.kubernetes.io/part-of: reacq
type: Opaque
stringData:
  uri: postgresql://reacq@reacq-postgres:5432/reacq
  password: change-me
