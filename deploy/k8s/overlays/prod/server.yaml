# Four worker threads on four dedicated CPUs (requests = limits: Guaranteed QoS, no CPU
# throttling), the default cache budgets (2048 + 256 MiB) inside a 4 GiB limit.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: rigless-server
spec:
  replicas: 3
  template:
    spec:
      containers:
        - name: rigless-server
          env:
            - name: RIGLESS_THREADS
              value: "4"
            - name: RIGLESS_CACHE_PREPARED_MIB
              value: "2048"
            - name: RIGLESS_CACHE_UPLOAD_MIB
              value: "256"
          resources:
            requests:
              cpu: "4"
              memory: 4Gi
            limits:
              cpu: "4"
              memory: 4Gi
---
# Target: 3 frames in flight per pod = 75 % of its 4 worker threads.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: rigless-server
spec:
  minReplicas: 3
  maxReplicas: 20
  metrics:
    - type: Pods
      pods:
        metric:
          name: rigless_frames_in_flight
        target:
          type: AverageValue
          averageValue: "3"
