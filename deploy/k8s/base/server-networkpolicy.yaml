# The servers accept the gRPC API only from the proxy pods and the metrics port only from
# Prometheus (namespace "monitoring", pods labelled app.kubernetes.io/name=prometheus, as
# kube-prometheus-stack labels them; adjust to your monitoring stack). The kubelet's probes
# come from the node, which NetworkPolicy implementations let through.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: rigless-server
  labels:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: server
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: rigless
      app.kubernetes.io/component: server
  policyTypes:
    - Ingress
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: rigless
              app.kubernetes.io/component: proxy
      ports:
        - port: 50051
          protocol: TCP
    - from:
        - namespaceSelector:
            matchLabels:
              kubernetes.io/metadata.name: monitoring
          podSelector:
            matchLabels:
              app.kubernetes.io/name: prometheus
      ports:
        - port: 9090
          protocol: TCP
