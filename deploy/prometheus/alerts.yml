# Alerting rules for rigless, on the metrics the server exports (docs/service.md,
# "Metrics"). Check: promtool check rules deploy/prometheus/alerts.yml
# Every rule groups by namespace so that dev and prod (and the "local" static job) alert
# separately. Thresholds are starting points: docs/deploy.md "Sizing replicas".
groups:
  - name: rigless.errors
    rules:
      # Server-side failures. NOT_FOUND (a mesh to upload), INVALID_ARGUMENT (a bad request),
      # CANCELLED (the client went away) and RESOURCE_EXHAUSTED (saturation, below) are not
      # counted as errors here.
      - alert: RiglessHighErrorRate
        expr: |
          sum by (namespace) (rate(rigless_requests_total{code=~"INTERNAL|UNKNOWN|DATA_LOSS|UNAVAILABLE|DEADLINE_EXCEEDED|UNIMPLEMENTED"}[5m]))
            / sum by (namespace) (rate(rigless_requests_total[5m]))
            > 0.02
        for: 10m
        labels:
          severity: critical
        annotations:
          summary: "rigless: {{ $value | humanizePercentage }} of calls fail (namespace {{ $labels.namespace }})"
          description: >-
            More than 2 % of rigless calls ended with a server-side gRPC error over 5
            minutes. By method and code: sum by (method, code)
            (rate(rigless_requests_total[5m])); the JSON logs' stream_done events carry the
            codes.

      - alert: RiglessRequestsRejected
        expr: |
          sum by (namespace) (rate(rigless_requests_total{code="RESOURCE_EXHAUSTED"}[5m]))
            / sum by (namespace) (rate(rigless_requests_total[5m]))
            > 0.01
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "rigless rejects {{ $value | humanizePercentage }} of calls: queue full or limits (namespace {{ $labels.namespace }})"
          description: >-
            RESOURCE_EXHAUSTED means QUEUE_FULL (every worker busy and --queue full),
            --max-streams open streams, or a size limit. Clients back off and retry; if it
            persists, the HPA is at maxReplicas or is not getting rigless_frames_in_flight.

  - name: rigless.latency
    rules:
      # Frame latency: the server time of one frame is the sum of its per-frame stages
      # ("decode" is left out: it also counts the Draco decoding of uploads; a frame's own
      # decode is about 0.1 ms).
      - alert: RiglessFrameTimeHigh
        expr: |
          sum by (namespace) (rate(rigless_stage_seconds_sum{stage=~"encoder|kabsch|decoder|refine|lbs|codec"}[5m]))
            / sum by (namespace) (rate(rigless_frames_total[5m]))
            > 0.1
          and sum by (namespace) (rate(rigless_frames_total[5m])) > 0
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "rigless: {{ $value | humanizeDuration }} of server time per frame (namespace {{ $labels.namespace }})"
          description: >-
            The mean server time per frame (all per-frame stages, from rigless_stage_seconds)
            is above 100 ms over 5 minutes; on the demo it is about 14 ms, 95 % of it the
            encoder. Look for CPU throttling (limits below RIGLESS_THREADS) or large meshes.

      - alert: RiglessEncoderLatencyP99High
        expr: |
          histogram_quantile(0.99, sum by (namespace, le) (rate(rigless_stage_seconds_bucket{stage="encoder"}[5m])))
            > 0.25
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "rigless: p99 encoder time per frame is {{ $value | humanizeDuration }} (namespace {{ $labels.namespace }})"
          description: >-
            The encoder (the network's per-frame pass over the source proxy) dominates a
            frame's time; its p99 over 5 minutes is above 250 ms.

      - alert: RiglessStageLatencyP99High
        expr: |
          histogram_quantile(0.99, sum by (namespace, stage, le) (rate(rigless_stage_seconds_bucket{stage!~"prepare|decode"}[5m])))
            > 0.5
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "rigless: p99 of stage {{ $labels.stage }} is {{ $value | humanizeDuration }} (namespace {{ $labels.namespace }})"
          description: >-
            A per-frame stage of rigless_stage_seconds has a p99 above 500 ms over 5 minutes
            (prepare and decode, which also time new meshes and uploads, are left out).

      - alert: RiglessQueueTimeHigh
        expr: |
          histogram_quantile(0.99, sum by (namespace, le) (rate(rigless_queue_seconds_bucket[5m])))
            > 0.1
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "rigless: p99 wait for a worker thread is {{ $value | humanizeDuration }} (namespace {{ $labels.namespace }})"
          description: >-
            Work waits for a worker (rigless_queue_seconds p99 above 100 ms): the replicas
            are saturated. The HPA should be adding replicas; check it is not at maxReplicas.

  - name: rigless.cache
    rules:
      - alert: RiglessCacheHitRatioLow
        expr: |
          sum by (namespace) (rate(rigless_cache_hits_total[15m]))
            / (sum by (namespace) (rate(rigless_cache_hits_total[15m])) + sum by (namespace) (rate(rigless_cache_misses_total[15m])))
            < 0.8
          and (sum by (namespace) (rate(rigless_cache_hits_total[15m])) + sum by (namespace) (rate(rigless_cache_misses_total[15m]))) > 0.05
        for: 30m
        labels:
          severity: warning
        annotations:
          summary: "rigless: prepared-mesh cache hit ratio {{ $value | humanizePercentage }} (namespace {{ $labels.namespace }})"
          description: >-
            Fewer than 80 % of prepared-mesh lookups hit the cache. Either the proxy is not
            hashing on x-rigless-target (check the proxy config, or that clients send the
            header), replicas churn (scale events empty caches), or
            RIGLESS_CACHE_PREPARED_MIB is too small for the working set
            (rate(rigless_cache_evictions_total[15m]) > 0).

  - name: rigless.saturation
    rules:
      - alert: RiglessWorkerQueueBacklog
        expr: |
          max by (namespace, pod) (avg_over_time(rigless_worker_queue_length[5m])) > 8
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "rigless: {{ $value }} tasks waiting for a worker on {{ $labels.pod }} (namespace {{ $labels.namespace }})"
          description: >-
            A replica has had more than 8 tasks waiting for a worker thread on average for 10
            minutes (--queue bounds it; beyond it calls get RESOURCE_EXHAUSTED). If only one
            replica is affected, one target is hot and the proxy's bounded load
            (hash-balance-factor) is spreading less than needed.

      - alert: RiglessFramesInFlightHigh
        expr: |
          avg by (namespace) (avg_over_time(rigless_frames_in_flight[10m]))
            > 1.5 * avg by (namespace) (max_over_time(rigless_workers_busy[10m]))
          and avg by (namespace) (avg_over_time(rigless_frames_in_flight[10m])) > 1
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "rigless: frames in flight are 1.5x the busy workers for 15 minutes (namespace {{ $labels.namespace }})"
          description: >-
            rigless_frames_in_flight (the HPA's metric) stays well above the workers that can
            run them: the HPA is at maxReplicas, or prometheus-adapter does not serve the
            metric (kubectl describe hpa rigless-server).

  - name: rigless.availability
    rules:
      # "up" is Prometheus' own series for each scrape target (the one metric here that the
      # server does not export).
      - alert: RiglessReplicaDown
        expr: |
          up{job=~"rigless|rigless-local"} == 0
        for: 2m
        labels:
          severity: warning
        annotations:
          summary: "rigless replica {{ $labels.pod }} does not answer scrapes (namespace {{ $labels.namespace }})"
          description: >-
            Prometheus could not scrape {{ $labels.instance }} for 2 minutes.
