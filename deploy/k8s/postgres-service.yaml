# The job store's address inside the cluster: impactsim-postgres:5432.
apiVersion: v1
kind: Service
metadata:
  name: impactsim-postgres
spec:
  selector:
    app: impactsim-postgres
  ports:
    - name: postgres
      port: 5432
      targetPort: postgres
