apiVersion: apps/v1
kind: Deployment
metadata:
  name: impactsim-server
spec:
  replicas: 3
  selector:
    matchLabels:
      app: impactsim-server
  template:
    metadata:
      labels:
        app: impactsim-server
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: server
          image: impactsim:latest
          # Off loopback only with a token and TLS: the pods do not start until
          # the two Secrets exist (docs/deployment.md shows how to make them).
          # The store: every replica on one PostgreSQL (postgres-statefulset.yaml),
          # its URI and password from the impactsim-store Secret
          # (docs/deployment.md); the job queue is the database's, so any pod
          # answers for any job.
          args: ["--listen", "0.0.0.0:50051", "--grace-period", "20",
                 "--token-file", "/etc/impactsim/auth/token",
                 "--tls-cert", "/etc/impactsim/tls/tls.crt", "--tls-key", "/etc/impactsim/tls/tls.key"]
          env:
            - name: CYCLONEDDS_URI
              value: file:///etc/impactsim/dds/cyclonedds.xml
            - name: IMPACTSIM_STORE
              valueFrom:
                secretKeyRef:
                  name: impactsim-store
                  key: uri
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef:
                  name: impactsim-store
                  key: password
          ports:
            - name: grpc
              containerPort: 50051
          # grpc.health.v1 through impactctl over TLS (Kubernetes' native gRPC
          # probe speaks plaintext only); health checks need no token. The
          # certificate names localhost besides the Service.
          readinessProbe:
            exec:
              command: ["impactctl", "--server", "localhost:50051", "--tls-ca", "/etc/impactsim/tls/ca.crt",
                        "--rpc-timeout", "2", "health"]
            periodSeconds: 5
          livenessProbe:
            exec:
              command: ["impactctl", "--server", "localhost:50051", "--tls-ca", "/etc/impactsim/tls/ca.crt",
                        "--rpc-timeout", "2", "health"]
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: dds
              mountPath: /etc/impactsim/dds
            - name: auth
              mountPath: /etc/impactsim/auth
              readOnly: true
            - name: tls
              mountPath: /etc/impactsim/tls
              readOnly: true
      terminationGracePeriodSeconds: 30
      volumes:
        - name: dds
          configMap:
            name: impactsim-dds
        # kubectl -n impactsim create secret generic impactsim-auth --from-file=token=./token
        - name: auth
          secret:
            secretName: impactsim-auth
        # kubectl -n impactsim create secret generic impactsim-tls \
        #   --from-file=tls.crt --from-file=tls.key --from-file=ca.crt
        - name: tls
          secret:
            secretName: impactsim-tls
