# Headless Service of the server pods: one DNS A record per ready pod. The proxies resolve it
# (RIGLESS_PROXY_DNS_NAME in proxy-deployment.yaml) to fill their server slots; Prometheus
# finds the pods through kubernetes_sd (role: pod) and scrapes the metrics port.
# Clients do not use this Service: they call the proxy's Service "rigless".
apiVersion: v1
kind: Service
metadata:
  name: rigless-server-headless
  labels:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  # Only ready pods: a pod that is starting or draining is not handed to the proxies.
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
    - name: metrics
      port: 9090
      targetPort: metrics
      protocol: TCP
