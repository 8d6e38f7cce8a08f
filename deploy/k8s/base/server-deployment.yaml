# The rigless-server replicas. Stateless: any replica serves any call (a replica without a
# mesh answers MESH_NOT_FOUND and the client uploads it there); the proxy's consistent
# hashing keeps each target on one replica so its cache stays warm.
#
# Termination, in order (rolling update, scale-in, node drain):
#   1. the pod turns Terminating: the endpoints controller removes it from the headless
#      Service, so the proxies' DNS stops returning it;
#   2. preStop sleeps 10 s while that propagates (new calls may still arrive meanwhile);
#   3. the kubelet sends SIGTERM: the server turns its gRPC health NOT_SERVING (the proxies'
#      health check takes it out of rotation within 4 s) but keeps accepting new calls for
#      RIGLESS_DRAIN_DELAY (6 s, longer than that), then refuses new calls and gives the
#      calls in flight RIGLESS_GRACE seconds to finish, then exits 0;
#   4. SIGKILL only after terminationGracePeriodSeconds, counted from step 1, so it must
#      exceed preStop (10) + RIGLESS_DRAIN_DELAY (6) + RIGLESS_GRACE (30): 60 leaves a
#      margin (tests/deploy/test_deploy_configs.py checks the inequality).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: rigless-server
  labels:
    app.kubernetes.io/name: rigless
    app.kubernetes.io/component: server
spec:
  replicas: 2
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: rigless
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: rigless
        app.kubernetes.io/component: server
    spec:
      terminationGracePeriodSeconds: 60
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: rigless
              app.kubernetes.io/component: server
      containers:
        - name: rigless-server
          # The image built from the repository's Dockerfile; overlays pin it (images:).
          image: rigless
          imagePullPolicy: IfNotPresent
          # The image's ENTRYPOINT passes --listen 0.0.0.0:50051 --metrics-listen
          # 0.0.0.0:9090 --model /usr/share/rigless/models/default/model.safetensors; the
          # rest is configured through the environment (rigless-server --help).
          env:
            - name: RIGLESS_REPLICA
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # Worker threads: set it to the CPU limit. 0 would mean one per core of the
            # node, not of the container.
            - name: RIGLESS_THREADS
              value: "2"
            - name: RIGLESS_QUEUE
              value: "64"
            - name: RIGLESS_MAX_STREAMS
              value: "64"
            # Cache budgets; the memory limit below must stay above their sum plus the
            # model and the frames in flight.
            - name: RIGLESS_CACHE_PREPARED_MIB
              value: "1024"
            - name: RIGLESS_CACHE_UPLOAD_MIB
              value: "128"
            # Seconds new calls are still accepted after SIGTERM while the proxies' health
            # checks take the pod out, then seconds calls in flight get (see the
            # termination order above).
            - name: RIGLESS_DRAIN_DELAY
              value: "6"
            - name: RIGLESS_GRACE
              value: "30"
            # Connections take no new calls after this long (running streams finish on
            # them), so clients that talk to replicas directly (not through the proxy)
            # rebalance after a scale-out.
            - name: RIGLESS_MAX_CONNECTION_AGE
              value: "300"
            - name: RIGLESS_LOG_LEVEL
              value: info
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9090
              protocol: TCP
          # Native gRPC probes (grpc.health.v1; Kubernetes >= 1.24, GA in 1.27). SERVING
          # only once the model is loaded and validated; NOT_SERVING from SIGTERM on.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          lifecycle:
            preStop:
              exec:
                command: ["sleep", "10"]
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
