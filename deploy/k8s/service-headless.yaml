# Headless: DNS returns every pod, so gRPC clients balance themselves
# (impactctl --server dns:///impactsim-server.impactsim.svc.cluster.local:50051,
# round_robin), and DDS peers find every server.
apiVersion: v1
kind: Service
metadata:
  name: impactsim-server
spec:
  clusterIP: None
  selector:
    app: impactsim-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
