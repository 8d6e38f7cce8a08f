# What clients call: rigless.<namespace>.svc:50051 (gRPC, h2c). Port 8404 serves the
# proxy's /stats page, /metrics (HAProxy's Prometheus exporter) and /healthz.
apiVersion: v1
kind: Service
metadata:
  name: rigless
  labels:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: proxy
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: proxy
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
    - name: stats
      port: 8404
      targetPort: stats
      protocol: TCP
