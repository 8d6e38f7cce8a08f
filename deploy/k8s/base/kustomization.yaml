# rigless on Kubernetes: the server Deployment behind an HAProxy Deployment that hashes the
# x-rigless-target header (deploy/haproxy/haproxy.cfg), an HPA on the per-pod
# rigless_frames_in_flight metric (served through prometheus-adapter: see
# ../prometheus-adapter/), PodDisruptionBudgets and NetworkPolicies. Render an overlay:
#   kubectl kustomize deploy/k8s/overlays/prod | kubectl apply -f -
# Folders are listed under "bases": kubectl 1.20 (Debian 12's kubernetes-client, with
# kustomize v2.0.3) reads only files from "resources"; newer kustomize takes both and warns
# that "bases" is deprecated. Patches in the overlays are strategic-merge files for the same
# reason.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - server-deployment.yaml
  - server-services.yaml
  - server-hpa.yaml
  - server-pdb.yaml
  - server-networkpolicy.yaml
  - proxy-deployment.yaml
  - proxy-service.yaml
  - proxy-pdb.yaml
  - proxy-networkpolicy.yaml
bases:
  - ../../haproxy
