# prometheus-adapter rule that serves rigless_frames_in_flight through the custom metrics
# API (custom.metrics.k8s.io) as a per-pod metric, which the HPA in
# ../base/server-hpa.yaml scales on. Not part of the kustomize overlays: prometheus-adapter
# lives with the monitoring stack (namespace "monitoring" here) and reads one config for
# every application, so merge the rule below into its config. With the Helm chart
# (prometheus-community/prometheus-adapter) the same rule goes under values.yaml
# "rules.custom:" (list items as below). Apply as is only when this is the adapter's
# whole config:
#   kubectl apply -f deploy/k8s/prometheus-adapter/rigless-adapter-config.yaml
#   kubectl -n monitoring rollout restart deployment prometheus-adapter
# Check: kubectl get --raw \
#   "/apis/custom.metrics.k8s.io/v1beta1/namespaces/rigless/pods/*/rigless_frames_in_flight"
#
# The series need "namespace" and "pod" labels: deploy/prometheus/prometheus.yml's
# kubernetes_sd job sets them. The query averages the gauge over a minute so that one
# burst does not scale the Deployment.
apiVersion: v1
kind: ConfigMap
metadata:
  name: prometheus-adapter
  namespace: monitoring
  labels:
    app.kubernetes.io/name: prometheus-adapter
data:
  config.yaml: |
    rules:
      - seriesQuery: 'rigless_frames_in_flight{namespace!="",pod!=""}'
        resources:
          overrides:
            namespace:
              resource: namespace
            pod:
              resource: pod
        name:
          matches: "^rigless_frames_in_flight$"
          as: "rigless_frames_in_flight"
        metricsQuery: 'sum(avg_over_time(<<.Series>>{<<.LabelMatchers>>}[1m])) by (<<.GroupBy>>)'
