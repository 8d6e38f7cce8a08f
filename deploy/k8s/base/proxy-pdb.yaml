apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: rigless-proxy
  labels:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: proxy
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: rigless
      app.kubernetes.io/component: proxy
