# kustomize base: kubectl apply -k deploy/k8s
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: impactsim
commonLabels:
  app.kubernetes.io/name: impactsim
resources:
  - namespace.yaml
  - configmap-dds.yaml
  - postgres-statefulset.yaml
  - postgres-service.yaml
  - deployment.yaml
  - service-headless.yaml
  - pdb.yaml
  - hpa.yaml
