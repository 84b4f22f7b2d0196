# A sweep as a Kubernetes Indexed Job: one shard per completion index, on a volume every pod
# shares. Build the image from the repository's root (`docker build -t reasonable:0.1.0 .`),
# push it where the cluster pulls from, then:
#
#   kubectl apply -f deploy/k8s/sweep-job.yaml
#   kubectl wait --for=condition=complete --timeout=2h job/reasonable-sweep
#   kubectl apply -f deploy/k8s/merge-job.yaml
#
# `completions` and SHARDS must be the same number. A pod that fails is retried, and its shard
# resumes from the rows it had finished. The rows end up on the volume in
# /data/paper_1000/merged/runs.{csv,parquet} (docs/sweeps.md).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: reasonable-sweeps
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: reasonable-sweep
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: reasonable:0.1.0
          workingDir: /opt/reasonable
          command: ["bash", "deploy/sweep-shard.sh", "sweeps/paper_1000.toml", "/data/paper_1000"]
          env:
            - name: SHARDS
              value: "8"
            - name: JOBS
              value: "2"
          resources:
            requests:
              cpu: "2"
              memory: 256Mi
            limits:
              memory: 512Mi
          volumeMounts:
            - name: sweeps
              mountPath: /data
      volumes:
        - name: sweeps
          persistentVolumeClaim:
            claimName: reasonable-sweeps
