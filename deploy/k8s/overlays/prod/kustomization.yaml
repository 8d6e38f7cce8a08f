# Production: three 4-CPU server replicas to start with (the HPA grows them to 20), three
# proxies, namespace rigless. Set the image to what your registry holds.
#   kubectl kustomize deploy/k8s/overlays/prod | kubectl apply -f -
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: rigless
bases:
  - ../../base
resources:
  - namespace.yaml
images:
  - name: rigless
    newName: registry.example.com/rigless
    newTag: 0.1.0
  - name: haproxy
    newTag: "2.6"
patchesStrategicMerge:
  - server.yaml
  - proxy.yaml
