# reacq-server: three replicas on one PostgreSQL database (the fleet), spread over nodes, TLS and
# tokens from Secrets, metrics scraped on 9464.
# Probes: grpc.health.v1 through reacqctl over TLS (kubelet's own grpc probe cannot speak TLS),
# NOT_SERVING until the objects are loaded. The startupProbe gives a start (a database
# unreachable at start, a large load) 10 minutes before liveness counts; once loaded the server
# stays SERVING when the database goes away, because Detect goes on from memory and only changes
# fail with UNAVAILABLE, so liveness does not restart pods for a database outage.
# Objects, views and last-seen records are shared through the database: every replica knows
# every object. What stays per pod (deploy/README.md): camera calibrations, the frame cache
# behind Teach frame_ref, Watch frames and tracks; a camera's stream should stay on one pod.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: reacq-server
  labels:
    app.kubernetes.io/name: reacq-server
    app.kubernetes.io/part-of: reacq
spec:
  replicas: 3
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: reacq-server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: reacq-server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 15
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: DoNotSchedule
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: reacq-server
        - maxSkew: 1
          topologyKey: topology.kubernetes.io/zone
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: reacq-server
      # The schema first: reacq-server --migrate as the database's owner (idempotent, serialised
      # between pods by an advisory lock); the server itself runs as reacq_serving, which has no
      # DDL rights.
      initContainers:
        - name: migrate
          image: registry.example.com/reacq/reacq-server:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["/usr/local/bin/reacq-server"]
          args: ["--migrate", "--db", "$(REACQ_OWNER_URI)"]
          env:
            - name: REACQ_OWNER_URI
              valueFrom:
                secretKeyRef:
                  name: reacq-db
                  key: owner-uri
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef:
                  name: reacq-db
                  key: owner-password
          resources:
            requests:
              cpu: 100m
              memory: 128Mi
            limits:
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: pg-ca
              mountPath: /etc/reacq-pg-tls
              readOnly: true
      containers:
        - name: reacq-server
          # Pinned: the release's version (reacq-server --version); pin the digest too once pushed
          # (IMAGE@sha256:...). Built by scripts/build-image.sh --tag ...
          image: registry.example.com/reacq/reacq-server:0.1.0
          imagePullPolicy: IfNotPresent
          # The entry adds --config /etc/reacq/reacq-server.conf --listen 0.0.0.0:50051 and TLS
          # from /etc/reacq-tls; tokens and metrics are in the ConfigMap.
          args: ["--db", "$(REACQ_DB_URI)"]
          env:
            - name: REACQ_DB_URI
              valueFrom:
                secretKeyRef:
                  name: reacq-db
                  key: uri
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef:
                  name: reacq-db
                  key: password
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9464
          startupProbe:
            exec:
              command: &health ["/usr/local/bin/reacqctl", "--server", "127.0.0.1:50051",
                                "--tls-ca", "/etc/reacq-tls/ca.crt",
                                "--tls-server-name", "reacq-server", "--timeout", "4", "health"]
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 120
          readinessProbe:
            exec:
              command: *health
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 2
          livenessProbe:
            exec:
              command: *health
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          # docs/MEMORY.md: with the ConfigMap's limits (workers = 2, the defaults otherwise) the
          # worst case is 5.86 GB (reacq_memory_bound_bytes 5856075776; deploy/check.sh starts
          # the server with the ConfigMap and checks the limit covers it). Measured under the
          # heaviest load test: 1.77 GB peak, 61 MB idle.
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              memory: 6Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: conf
              mountPath: /etc/reacq
              readOnly: true
            - name: tls
              mountPath: /etc/reacq-tls
              readOnly: true
            - name: auth
              mountPath: /etc/reacq-auth
              readOnly: true
            - name: pg-ca
              mountPath: /etc/reacq-pg-tls
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: conf
          configMap:
            name: reacq-server-conf
        # tls.crt and tls.key (the server's certificate, naming reacq-server and
        # reacq-server.NAMESPACE.svc) and ca.crt (for the probes): deploy/kubernetes/secret.yaml.
        - name: tls
          secret:
            secretName: reacq-tls
            defaultMode: 0440
        - name: auth
          secret:
            secretName: reacq-auth
            defaultMode: 0440
        # The CA of PostgreSQL's certificate (sslrootcert in the Secret reacq-db's uri).
        - name: pg-ca
          secret:
            secretName: reacq-postgres-tls
            items:
              - key: ca.crt
                path: ca.crt
        - name: tmp
          emptyDir: {}
---
# At most one replica down for a voluntary disruption (a node drain, an upgrade).
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: reacq-server
  labels:
    app.kubernetes.io/name: reacq-server
    app.kubernetes.io/part-of: reacq
spec:
  minAvailable: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: reacq-server
---
apiVersion: v1
kind: Service
metadata:
  name: reacq-server
  labels:
    app.kubernetes.io/name: reacq-server
    app.kubernetes.io/part-of: reacq
spec:
  selector:
    app.kubernetes.io/name: reacq-server
  # One client's calls on one pod: its Detect stream and its Teach by frame_ref of a frame that
  # stream sent (the frame cache is per pod; deploy/README.md).
  sessionAffinity: ClientIP
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
