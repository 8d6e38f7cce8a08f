apiVersion: apps/v1
kind: Deployment
metadata:
  name: rigless-proxy
spec:
  replicas: 3
  template:
    spec:
      containers:
        - name: haproxy
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 512Mi
