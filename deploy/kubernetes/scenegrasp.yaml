# scenegrasp on Kubernetes: the planner as a Deployment of stateless replicas behind one Service,
# scaled by a HorizontalPodAutoscaler on the planner's own queue gauge. Checked against the
# Kubernetes 1.37 API schemas by tests/test_deploy.py (kubernetes-validate, strict).
#
#   kubectl create secret generic scenegrasp-token --from-file=token=TOKEN_FILE
#   kubectl apply -f deploy/kubernetes/scenegrasp.yaml
#
# The image is the repository's Dockerfile (serve-only environment); push it where the cluster
# pulls from and set `image` below. On GPU nodes use the CUDA image (Dockerfile header) and add
# `nvidia.com/gpu: 1` to the container's limits (and a memory limit measured on the GPU node):
# `--device auto` then plans on the GPU. Each
# replica keeps both networks warm and plans `--workers` requests at a time; `--max-queue` bounds
# what it admits (full: 429 / RESOURCE_EXHAUSTED with Retry-After at once).
---
apiVersion: v1
kind: Service
metadata:
  name: scenegrasp
  labels: {app.kubernetes.io/name: scenegrasp}
spec:
  selector: {app.kubernetes.io/name: scenegrasp}
  ports:
    - {name: http, port: 8000, targetPort: http}
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: scenegrasp
  labels: {app.kubernetes.io/name: scenegrasp}
spec:  # no replicas: the autoscaler sets them (an apply would reset them)
  selector:
    matchLabels: {app.kubernetes.io/name: scenegrasp}
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 0, maxSurge: 1}  # a new replica is ready (models warm) before an old one drains
  template:
    metadata:
      labels: {app.kubernetes.io/name: scenegrasp}
      annotations:  # for a Prometheus that scrapes annotated pods (it needs the token too: bearer_token_file)
        prometheus.io/scrape: "true"
        prometheus.io/port: "8000"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM drains: readiness goes false, new plans get 503 / UNAVAILABLE, admitted plans
      # finish within the server's GRACE_S (30 s), then it exits 0. The pod gets that and a margin.
      terminationGracePeriodSeconds: 45
      containers:
        - name: planner
          image: scenegrasp:0.1.0
          # --precision auto (the default): the grasp network in bf16 where the GPU or CPU computes it natively (docs/results.md: latency)
          args: [serve, --http-port, "8000", --grpc-port, "50051", --device, auto, --precision, auto, --max-queue, "8", --workers, "2",
                 --token-file, /var/run/secrets/scenegrasp/token]
          ports:
            - {name: http, containerPort: 8000}
            - {name: grpc, containerPort: 50051}
          env:
            - {name: OMP_NUM_THREADS, value: "2"}  # torch's threads = the CPUs requested below
          resources:
            requests: {cpu: "2", memory: 2Gi}  # one CPU replica, two workers: level at 1.65-1.70 GB over an hour of real frames, 0.9 GB over simulated ones (docs/deployment.md, "Memory")
            limits: {memory: 2560Mi}  # CPU: a peak of 1.77 GB over real frames; a CUDA process holds more (its runtime): measure it before setting a GPU pod's
          # liveness: the process answers (/healthz is open, needs no token, never waits on a plan)
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            failureThreshold: 3
          # readiness: the models are warm and the server is not draining (gRPC health, open like /healthz)
          readinessProbe:  # answered on a spare gRPC thread, never behind the queue
            grpc: {port: 50051}
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          startupProbe:  # loading and warming both networks: about 20 s on two CPU cores
            grpc: {port: 50051}
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 36
          lifecycle:
            preStop:  # keep serving while the endpoints drop this pod, then SIGTERM starts the drain
              sleep: {seconds: 5}
          volumeMounts:
            - {name: token, mountPath: /var/run/secrets/scenegrasp, readOnly: true}
      volumes:
        - name: token
          secret: {secretName: scenegrasp-token}
---
# Scale on plans admitted per replica (scenegrasp_queue_depth: waiting or running). Needs the
# gauge in the custom metrics API (e.g. prometheus-adapter with a rule for scenegrasp_queue_depth).
# At 4 per replica a replica is half full (--max-queue 8): add replicas before clients see 429s.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: scenegrasp
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: scenegrasp}
  minReplicas: 1
  maxReplicas: 8
  metrics:
    - type: Pods
      pods:
        metric: {name: scenegrasp_queue_depth}
        target: {type: AverageValue, averageValue: "4"}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: scenegrasp
spec:
  maxUnavailable: 1  # one replica at a time may be evicted (a lone replica too, or a node drain would hang)
  selector:
    matchLabels: {app.kubernetes.io/name: scenegrasp}
