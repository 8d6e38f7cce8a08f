# HAProxy in front of the servers: gRPC over h2c, consistent hashing on x-rigless-target
# with bounded load (hash-balance-factor 400), a grpc.health.v1 check per replica. Its
# configuration is deploy/haproxy/haproxy.cfg, the same file the local multi-process setup
# runs, here as the generated ConfigMap rigless-haproxy; the environment below selects the
# DNS mode: server slots filled from the headless Service's A records.
#
# Envoy / Istio equivalent (no proxy Deployment; the sidecars or a gateway do the hashing):
#   Istio DestinationRule for rigless-server-headless:
#     trafficPolicy.loadBalancer.consistentHash:
#       httpHeaderName: x-rigless-target
#       maglev: {}            # or ringHash: {minimumRingSize: 1024}
#   Envoy cluster: lb_policy: MAGLEV (or RING_HASH), route hash_policy:
#     [{header: {header_name: x-rigless-target}}], plus
#     common_lb_config.consistent_hashing_lb_config.hash_balance_factor: 400 (bounded load),
#     and health_checks with grpc_health_check: {}.
#   docs/deploy.md has the full snippets.
#
# Termination: preStop waits 5 s for the Service endpoints to drop this pod, then sends the
# master process SIGUSR1 (graceful stop: unbind, let streams finish); haproxy.cfg's
# hard-stop-after 60s bounds that. terminationGracePeriodSeconds covers 5 + 60 + margin.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: rigless-proxy
  labels:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: proxy
spec:
  replicas: 2
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: rigless
      app.kubernetes.io/component: proxy
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: rigless
        app.kubernetes.io/component: proxy
    spec:
      terminationGracePeriodSeconds: 75
      automountServiceAccountToken: false
      securityContext:
        # the official haproxy image's "haproxy" user (numeric, so runAsNonRoot can verify it)
        runAsNonRoot: true
        runAsUser: 99
        runAsGroup: 99
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: rigless
              app.kubernetes.io/component: proxy
      containers:
        - name: haproxy
          image: haproxy:2.6
          imagePullPolicy: IfNotPresent
          # -W: master-worker (SIGUSR2 reloads, the runtime API below); -db: stay in the
          # foreground, log to stdout.
          command: ["haproxy"]
          args: ["-W", "-db", "-f", "/usr/local/etc/haproxy/haproxy.cfg"]
          env:
            - name: POD_NAMESPACE
              valueFrom:
                fieldRef:
                  fieldPath: metadata.namespace
            - name: RIGLESS_PROXY_DNS_NAME
              value: rigless-server-headless.$(POD_NAMESPACE).svc.cluster.local
            - name: RIGLESS_PROXY_DNS_PORT
              value: "50051"
            - name: RIGLESS_PROXY_DNS_SLOTS
              value: "32"
            - name: RIGLESS_PROXY_LISTEN
              value: 0.0.0.0:50051
            - name: RIGLESS_PROXY_STATS
              value: 0.0.0.0:8404
            - name: RIGLESS_PROXY_SOCKET
              value: /var/run/rigless-haproxy/admin.sock
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: stats
              containerPort: 8404
              protocol: TCP
          readinessProbe:
            httpGet:
              path: /healthz
              port: stats
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: stats
            periodSeconds: 10
            failureThreshold: 3
          lifecycle:
            preStop:
              exec:
                command: ["/bin/sh", "-c", "sleep 5; kill -USR1 1; sleep 60"]
          resources:
            requests:
              cpu: 250m
              memory: 128Mi
            limits:
              cpu: "1"
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /usr/local/etc/haproxy
              readOnly: true
            - name: run
              mountPath: /var/run/rigless-haproxy
      volumes:
        - name: config
          configMap:
            name: rigless-haproxy
        - name: run
          emptyDir: {}
