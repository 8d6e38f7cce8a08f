# Scales the servers on rigless_frames_in_flight (frames queued or being computed on a
# replica, a gauge the server exports), averaged over the pods. Kubernetes reads it from
# the custom metrics API, which prometheus-adapter serves from Prometheus: install the rule
# in ../prometheus-adapter/rigless-adapter-config.yaml.
#
# A stream has at most one frame in flight on the server (frame i+1 is read after frame i
# is answered), so frames in flight per pod ~ streams being worked on. With RIGLESS_THREADS
# workers a pod is saturated at frames in flight = threads; the target leaves headroom
# (75 % of the threads) so that a scale-out starts before frames queue. Overlays set it with
# the threads. docs/deploy.md "Sizing replicas" explains the numbers.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: rigless-server
  labels:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: rigless-server
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Pods
      pods:
        metric:
          name: rigless_frames_in_flight
        target:
          type: AverageValue
          averageValue: "1500m"
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 30
      policies:
        - type: Pods
          value: 4
          periodSeconds: 60
    # Streams are long and a new replica starts cold (empty cache): scale in slowly.
    scaleDown:
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 120
