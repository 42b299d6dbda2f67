# The merge after docs/cluster/npt-indexed-job.yaml has ended: one pod joins the 16 shards'
# summaries into /data/out/npt-batch-summary.json and prints the totals. It fails (exit status 1,
# reason in its log) when a shard is missing or unfinished, or an item failed.
#   kubectl apply -f docs/cluster/npt-merge-job.yaml && kubectl logs -f job/npt-merge
# Delete it (kubectl delete job npt-merge) before applying it again.
apiVersion: batch/v1
kind: Job
metadata:
  name: npt-merge
spec:
  backoffLimit: 0                 # a merge that fails says why; running it again changes nothing
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: npt
          image: npt:latest       # EDIT: the image of npt-indexed-job.yaml (it needs a shell too)
          command:
            - sh
            - -c
            # EDIT: the output folder and the number of shards of npt-indexed-job.yaml
            - exec npt batch --merge /data/out/npt-batch-summary-shard-*-of-16.json
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: npt-data   # EDIT: the claim of npt-indexed-job.yaml
