# A sweep as a Kubernetes Indexed Job: N pods, each `agv sweep --shards N`, which reads its
# shard's index from JOB_COMPLETION_INDEX (set by Kubernetes for completionMode: Indexed).
# Every pod appends to its own results-I.jsonl in one shared volume; a pod that is killed and
# restarted skips the runs its file already holds. Merge when the Job is complete:
#
#   kubectl apply -f deploy/k8s/sweep-job.yaml
#   kubectl wait --for=condition=complete job/agv-sweep --timeout=24h
#   kubectl cp <any pod with the volume>:/out ./out && agv sweep-report out --html out/report.html
#
# Set `completions`, `parallelism` and --shards to the same N. The image is deploy/Dockerfile's.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: agv-sweep-results
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 20Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: agv-sweep
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: agv
          image: agv:latest
          args:
            - sweep
            - /opt/agv/deploy/sweeps/every_world.toml
            - --out
            - /out
            - --shards
            - "16"
            - --jobs
            - "2"
          resources:
            requests:
              cpu: "2"
              memory: 4Gi
            limits:
              memory: 8Gi
          volumeMounts:
            - name: results
              mountPath: /out
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: agv-sweep-results
