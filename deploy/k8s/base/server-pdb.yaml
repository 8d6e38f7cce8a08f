# Voluntary disruptions (node drains, cluster upgrades) take at most one server pod at a
# time; each one drains as in server-deployment.yaml. maxUnavailable rather than
# minAvailable so that a one-replica dev namespace can still be drained.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: rigless-server
  labels:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: server
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: rigless
      app.kubernetes.io/component: server
