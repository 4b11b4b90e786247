# The portfolio sweep (rally exp portfolio, its defaults) as a Kubernetes Indexed Job of
# four shards, each writing its JSON lines to a volume all of them share:
#   kubectl apply -f deploy/sweep/portfolio-job.yaml
# then, with the volume mounted at sweep-out/ (e.g. in a pod of your own), the whole
# sweep's table and figures:
#   rally exp merge --from "$(ls sweep-out/shard-*-of-4.jsonl | paste -sd,)" portfolio --out sweep-out
# The image is yours: any image with rally on its PATH and this folder at /rally/deploy.
apiVersion: batch/v1
kind: Job
metadata:
  name: rally-portfolio
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.org/rally:latest
          command: ["/rally/deploy/sweep/run-shard.sh", "portfolio"]
          env:
            # JOB_COMPLETION_INDEX is set by Kubernetes; SHARDS must equal completions.
            - name: SHARDS
              value: "4"
            - name: SWEEP_DIR
              value: /sweep-out
            - name: RAYON_NUM_THREADS
              value: "8"
          resources:
            requests:
              cpu: "8"
          volumeMounts:
            - name: sweep-out
              mountPath: /sweep-out
      volumes:
        - name: sweep-out
          persistentVolumeClaim:
            claimName: rally-sweep-out
