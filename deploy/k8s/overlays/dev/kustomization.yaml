# Development: one small replica of each, namespace rigless-dev.
#   kubectl kustomize deploy/k8s/overlays/dev | kubectl apply -f -
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: rigless-dev
bases:
  - ../../base
resources:
  - namespace.yaml
images:
  - name: rigless
    newName: rigless
    newTag: dev
patchesStrategicMerge:
  - server.yaml
  - proxy.yaml
