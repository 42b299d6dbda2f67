#!/bin/bash
# npt batch as a Slurm array job: each array task runs one shard of the job, then one more job
# merges the shards' summaries into one report (docs/CLUSTER.md).
#
# Edit the lines marked EDIT, then submit (from the folder the logs should go to):
#
#   jid=$(sbatch --parsable docs/cluster/npt-array.sbatch)
#   sbatch --dependency=afterany:${jid%%;*} --array=0 docs/cluster/npt-array.sbatch merge
#
# The second line queues the merge after every task has ended (afterany: also when some failed,
# so the merge can say which). Its --array=0 replaces the array below: the merge is one task.
# To rerun chosen shards later (say 3 and 7, after a time limit), submit them alone; finished
# outputs are skipped:
#
#   sbatch --array=3,7 docs/cluster/npt-array.sbatch
#
#SBATCH --job-name=npt-batch
#SBATCH --array=0-15                # EDIT: 0-(SHARDS-1), SHARDS as below; no step (:2), no list
#SBATCH --cpus-per-task=8           # EDIT: the CPU backend uses the cores Slurm gives the task
#SBATCH --mem=16G                   # EDIT
#SBATCH --time=04:00:00             # EDIT: a shard stopped by the limit resumes when rerun
#SBATCH --output=npt-batch-%A_%a.out
##SBATCH --gres=gpu:1               # EDIT: remove one # to give each task a GPU
set -euo pipefail

SHARDS=16                                 # EDIT: the job's number of shards (see --array)
NPT=${NPT:-npt}                           # EDIT: the npt binary, if it is not on PATH
IDENTITY=/shared/npt/identity.obj         # EDIT: the identity mesh
POSES=/shared/npt/poses                   # EDIT: folder (or 'pattern*.glb') of pose sources
OUT=/shared/npt/out                       # EDIT: output folder, on storage every node sees
export NPT_WEIGHTS=/shared/npt/assets/weights/npt-mid-maxpool.safetensors   # EDIT: the model
EXTRA=(--format glb)                      # EDIT: other npt batch options (--recursive, --fps ...)

if [ "${1:-}" = merge ]; then
    # Exit status 1 when a shard is missing or unfinished, or an item failed (the report says).
    exec "$NPT" batch --merge "$OUT"/npt-batch-summary-shard-*-of-"$SHARDS".json
fi

# --shard auto: shard SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN of SLURM_ARRAY_TASK_COUNT when
# this array is the whole job; --shards keeps a rerun of some shards (--array=3,7) right, where
# the array ID is the shard index.
exec "$NPT" batch --identity "$IDENTITY" --poses "$POSES" -o "$OUT" \
    --shard auto --shards "$SHARDS" "${EXTRA[@]}"
