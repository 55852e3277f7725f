# The replicas' shared job store: one PostgreSQL 15 with its data on a
# PersistentVolumeClaim. Or use a managed/external database instead: drop
# this and postgres-service.yaml from kustomization.yaml and put its URI in
# the impactsim-store Secret (docs/deployment.md).
#   kubectl -n impactsim create secret generic impactsim-store \
#     --from-literal=uri=postgresql://impactsim@impactsim-postgres:5432/impactsim \
#     --from-literal=password="$(openssl rand -hex 24)"
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: impactsim-postgres
spec:
  serviceName: impactsim-postgres
  replicas: 1
  selector:
    matchLabels:
      app: impactsim-postgres
  template:
    metadata:
      labels:
        app: impactsim-postgres
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 999
        fsGroup: 999
      containers:
        - name: postgres
          image: postgres:15-bookworm
          env:
            - name: POSTGRES_USER
              value: impactsim
            - name: POSTGRES_DB
              value: impactsim
            - name: POSTGRES_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: impactsim-store
                  key: password
            - name: PGDATA
              value: /var/lib/postgresql/data/pgdata
          ports:
            - name: postgres
              containerPort: 5432
          readinessProbe:
            exec:
              command: ["pg_isready", "-U", "impactsim", "-d", "impactsim", "-h", "127.0.0.1"]
            periodSeconds: 5
          resources:
            requests:
              cpu: "500m"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: pgdata
              mountPath: /var/lib/postgresql/data
  volumeClaimTemplates:
    - metadata:
        name: pgdata
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 20Gi
