# Joins the shards of deploy/k8s/sweep-job.yaml once that Job is complete:
#
#   kubectl wait --for=condition=complete --timeout=2h job/reasonable-sweep
#   kubectl apply -f deploy/k8s/merge-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: reasonable-sweep-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: reasonable:0.1.0
          workingDir: /opt/reasonable
          command: ["bash", "deploy/sweep-merge.sh", "/data/paper_1000"]
          volumeMounts:
            - name: sweeps
              mountPath: /data
      volumes:
        - name: sweeps
          persistentVolumeClaim:
            claimName: reasonable-sweeps
