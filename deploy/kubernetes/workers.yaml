# Example: workers as a Deployment (scale with `kubectl scale deployment/phevlab-worker
# --replicas=N`). Workers are stateless: any pod may be killed; its lease runs out and the job is
# re-leased. terminationGracePeriodSeconds exceeds --grace-s so SIGTERM can finish or release.
apiVersion: v1
kind: Secret
metadata:
  name: phevlab-tokens
type: Opaque
stringData:
  worker-token: change-me
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: phevlab-worker
  labels: {app: phevlab-worker}
spec:
  replicas: 4
  selector:
    matchLabels: {app: phevlab-worker}
  template:
    metadata:
      labels: {app: phevlab-worker}
    spec:
      terminationGracePeriodSeconds: 90
      containers:
        - name: worker
          image: phevlab:latest
          args: ["work", "--coordinator", "http://phevlab-coordinator:8080", "--threads", "4", "--grace-s", "60"]
          env:
            - name: PHEVLAB_WORKER_TOKEN
              valueFrom:
                secretKeyRef: {name: phevlab-tokens, key: worker-token}
          resources:
            requests: {cpu: "4", memory: 2Gi}
            limits: {memory: 4Gi}
