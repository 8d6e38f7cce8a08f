# The proxy's configuration as a ConfigMap, generated from haproxy.cfg beside this file (the
# same file the local multi-process setup runs). It sits here, not in deploy/k8s/base,
# because kustomize only reads files at or below a kustomization's own folder; the base
# pulls this folder in as a base. The name gets a hash of the contents appended, so a
# changed haproxy.cfg rolls the proxy Deployment.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
configMapGenerator:
  - name: rigless-haproxy
    files:
      - haproxy.cfg
