# reacq-server.conf for every pod (deploy/reacq-server.conf documents each key). The database is
# given on the command line (--db from the Secret), not here.
apiVersion: v1
kind: ConfigMap
metadata:
  name: reacq-server-conf
  labels:
    app.kubernetes.io/part-of: reacq
data:
  reacq-server.conf: |
    [server]
    listen = 0.0.0.0:50051
    log_level = info
    shutdown_grace_s = 5

    [limits]
    max_detect_streams = 16
    max_watch_streams = 16
    queue_depth = 4
    workers = 0

    [engine]
    preset = default
