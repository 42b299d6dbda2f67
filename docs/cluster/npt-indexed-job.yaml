# npt batch as a Kubernetes Indexed Job: the pod of completion index I runs shard I of 16
# (npt batch --shard auto reads JOB_COMPLETION_INDEX; --shards gives the count, which Kubernetes
# does not export). docs/CLUSTER.md has the whole story. Edit the lines marked EDIT, then:
#
#   kubectl apply -f docs/cluster/npt-indexed-job.yaml
#   # wait until the Job has ended, whether Complete or Failed (some shard kept failing):
#   until kubectl get job npt-batch -o jsonpath='{.status.conditions[?(@.status=="True")].type}' \
#       | grep -qwE 'Complete|Failed'; do sleep 30; done
#   kubectl apply -f docs/cluster/npt-merge-job.yaml
#   kubectl logs -f job/npt-merge
#
# Needs Kubernetes 1.29 or later for backoffLimitPerIndex and podReplacementPolicy; on older
# clusters remove both and set backoffLimit (it then counts the failures of all indexes together).
apiVersion: batch/v1
kind: Job
metadata:
  name: npt-batch
spec:
  completionMode: Indexed
  completions: 16                 # EDIT: the number of shards; --shards below must say the same
  parallelism: 16                 # EDIT: pods at once (up to completions)
  backoffLimitPerIndex: 2         # retries of each shard; a retry skips the outputs it finished
  podReplacementPolicy: Failed    # a retry starts only once the failed pod is gone
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: npt
          image: npt:latest       # EDIT: an image with npt on PATH and the model file
          command:
            - npt
            - batch
            - --identity
            - /data/identity.obj  # EDIT: the identity mesh, on the shared volume
            - --poses
            - /data/poses         # EDIT: folder of pose sources
            - -o
            - /data/out           # EDIT: output folder (npt-merge-job.yaml reads it too)
            - --format
            - glb
            - --shard
            - auto
            - --shards
            - "16"                # EDIT: = completions
          env:
            - name: NPT_WEIGHTS   # EDIT: where the model is in the image
              value: /opt/npt/assets/weights/npt-mid-maxpool.safetensors
          resources:
            requests:
              cpu: "8"            # EDIT: with the limit below, the cores npt's CPU backend uses
              memory: 16Gi
            limits:
              cpu: "8"            # without a CPU limit npt would use every core of the node
              memory: 16Gi
              # nvidia.com/gpu: 1 # EDIT: uncomment for a GPU per pod (needs the device plugin)
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: npt-data   # EDIT: a ReadWriteMany claim every pod mounts
