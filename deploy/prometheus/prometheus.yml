# Prometheus scrape configuration for rigless: the server replicas' GET /metrics (port
# 9090, `metrics`), the proxies' HAProxy exporter (port 8404, /metrics), and a static job
# for replicas started by hand (the local multi-process setup in docs/deploy.md).
# Check: promtool check config deploy/prometheus/prometheus.yml  (also checks alerts.yml)
# Run locally: prometheus --config.file=deploy/prometheus/prometheus.yml \
#   --storage.tsdb.path=/tmp/rigless-prometheus --web.listen-address=127.0.0.1:9091
global:
  scrape_interval: 15s
  evaluation_interval: 15s
  external_labels:
    service: rigless

rule_files:
  - alerts.yml

scrape_configs:
  # Kubernetes: every server pod (labels from deploy/k8s/base) that exposes a container
  # port named "metrics". The namespace and pod labels are what prometheus-adapter maps to
  # Kubernetes objects for the HPA (deploy/k8s/prometheus-adapter/).
  - job_name: rigless
    metrics_path: /metrics
    kubernetes_sd_configs:
      - role: pod
    relabel_configs:
      - source_labels:
          - __meta_kubernetes_pod_label_app_kubernetes_io_name
          - __meta_kubernetes_pod_label_app_kubernetes_io_component
        regex: rigless;server
        action: keep
      - source_labels: [__meta_kubernetes_pod_container_port_name]
        regex: metrics
        action: keep
      - source_labels: [__meta_kubernetes_namespace]
        target_label: namespace
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: pod
      - source_labels: [__meta_kubernetes_pod_node_name]
        target_label: node

  # Kubernetes: the HAProxy pods' Prometheus exporter (haproxy_* metrics).
  - job_name: rigless-proxy
    metrics_path: /metrics
    kubernetes_sd_configs:
      - role: pod
    relabel_configs:
      - source_labels:
          - __meta_kubernetes_pod_label_app_kubernetes_io_name
          - __meta_kubernetes_pod_label_app_kubernetes_io_component
        regex: rigless;proxy
        action: keep
      - source_labels: [__meta_kubernetes_pod_container_port_name]
        regex: stats
        action: keep
      - source_labels: [__meta_kubernetes_namespace]
        target_label: namespace
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: pod

  # Replicas on one machine (docs/deploy.md "Several local replicas behind HAProxy"): one
  # target per replica's --metrics-listen, labelled like the Kubernetes job.
  - job_name: rigless-local
    metrics_path: /metrics
    static_configs:
      - targets: ["127.0.0.1:9191"]
        labels: {namespace: local, pod: replica1}
      - targets: ["127.0.0.1:9192"]
        labels: {namespace: local, pod: replica2}
      - targets: ["127.0.0.1:9193"]
        labels: {namespace: local, pod: replica3}
