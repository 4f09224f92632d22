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
    # TLS comes from the image's entry (/etc/reacq-tls, the Secret reacq-tls); tokens from the
    # Secret reacq-auth; metrics for the scrape annotations of reacq-server.yaml, on the pod
    # network (plain HTTP without authentication: allowed explicitly, issue 32; restrict it to
    # the scraper with a NetworkPolicy).
    auth_tokens = /etc/reacq-auth/tokens.txt
    metrics_listen = 0.0.0.0:9464
    metrics_allow_network = true
    log_level = info
    shutdown_grace_s = 5

    [limits]
    max_detect_streams = 16
    max_watch_streams = 16
    queue_depth = 4
    # Explicit: 0 would be one worker per core of the node, not of the pod's CPU request, and
    # the memory bound (docs/MEMORY.md) grows with every worker. 2 = requests.cpu; the memory
    # limit in reacq-server.yaml covers the bound of these values (checked by deploy/check.sh).
    workers = 2

    [engine]
    preset = default
