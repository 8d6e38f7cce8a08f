# One worker thread on one CPU, small caches (the memory limit stays above
# RIGLESS_CACHE_PREPARED_MIB + RIGLESS_CACHE_UPLOAD_MIB plus the model and frames).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: rigless-server
spec:
  replicas: 1
  template:
    spec:
      containers:
        - name: rigless-server
          env:
            - name: RIGLESS_THREADS
              value: "1"
            - name: RIGLESS_CACHE_PREPARED_MIB
              value: "256"
            - name: RIGLESS_CACHE_UPLOAD_MIB
              value: "64"
            - name: RIGLESS_LOG_LEVEL
              value: debug
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "1"
              memory: 1Gi
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: rigless-server
spec:
  minReplicas: 1
  maxReplicas: 3
  metrics:
    - type: Pods
      pods:
        metric:
          name: rigless_frames_in_flight
        target:
          type: AverageValue
          averageValue: "750m"
