# reacq-server: several replicas on one PostgreSQL database (the fleet), probed on
# grpc.health.v1 (NOT_SERVING until the objects are loaded: the pod is not ready while the
# database is unreachable at start; once loaded it stays SERVING when the database goes away,
# because Detect goes on from memory and only changes fail with UNAVAILABLE).
# Robots usually run a server next to their cameras; in a cluster, clients reach any replica
# through the Service: every replica knows every object.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: reacq-server
  labels:
    app.kubernetes.io/name: reacq-server
    app.kubernetes.io/part-of: reacq
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: reacq-server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: reacq-server
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      terminationGracePeriodSeconds: 15
      containers:
        - name: reacq-server
          image: localhost/reacq-server:latest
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
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50051
            # Loading a large database takes a while; the server retries an unreachable
            # database for as long as it takes, NOT_SERVING meanwhile.
            initialDelaySeconds: 30
            periodSeconds: 10
            failureThreshold: 30
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: conf
              mountPath: /etc/reacq
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: conf
          configMap:
            name: reacq-server-conf
        - name: tmp
          emptyDir: {}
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
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
