apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: impactsim-server
spec:
  minAvailable: 2
  selector:
    matchLabels:
      app: impactsim-server
