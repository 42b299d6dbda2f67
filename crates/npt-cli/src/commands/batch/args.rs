//! The command line of `npt batch`.

use super::shard::{self, ShardArg};
use crate::convert::JobArgs;
use crate::progress::ProgressArgs;
use std::path::PathBuf;

/// Put one identity into every pose of many pose sources.
///
/// Each pose source (a mesh, or an animated glTF) gives one output in OUTDIR named after it: a
/// posed mesh, or an animated .glb for an animation (or a folder of frames with `--split`).
/// Outputs are written atomically (temporary file, then rename), so a killed run never leaves a
/// broken file; existing outputs are skipped unless `--overwrite`. A bad input is reported and the
/// run goes on; a JSON summary lists every item with its status, time and error (and for each
/// finished item the report `npt transfer --report` writes, docs/REPORTS.md), rewritten as the
/// job goes (`"complete": false` and `pending` items until it ends), so a job killed by a time
/// limit still says what it finished. Two jobs pointed at one folder never write an output twice:
/// each output is claimed (a lock the system drops when its process ends) while it is made, and
/// a job that finds an output claimed skips it and says which job holds it; a second job with the
/// same summary file refuses to start. Exit status: 0
/// when every item succeeded or was skipped, 1 when any failed (or the job could not start).
///
/// On a cluster, `--shard auto` runs the share of one Slurm array task or Kubernetes Indexed Job
/// pod, and `--merge` joins the shards' summaries into one report (docs/CLUSTER.md).
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  npt batch --identity me.obj --poses poses/ -o out/
  npt batch --identity me.glb --poses 'captures/*.glb' --format glb -o out/ --fps 24
  npt batch --identity me.obj --poses poses/ -o out/ --shard 3/16     # one of 16 machines
  npt batch --identity me.obj --poses poses/ -o out/ --shard auto     # in a Slurm array job
  npt batch --identity me.obj --poses poses/ -o out/ --shard auto --shards 16   # Kubernetes
  npt batch --merge out/npt-batch-summary-shard-*-of-16.json          # then: one report
Sharding: items are sorted by path and shard I of N (0 <= I < N) takes every N-th one, starting at
I, so N machines split a job without talking to each other. `--shard auto` takes I and N from
the scheduler and prints which it used:
  Slurm array job: I = SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN, N = SLURM_ARRAY_TASK_COUNT.
    The array must be contiguous (--array=0-15 or 1-16; a step or a list would leave shards
    nobody runs, and is refused). With --shards N and an array that is not N contiguous tasks
    (a rerun of chosen shards: --array=3,7 --shards 16), each array ID is the shard index itself.
  Kubernetes Indexed Job: I = JOB_COMPLETION_INDEX, N = --shards (required: Kubernetes does not
    export the Job's completions).
Merging: --merge checks the summaries are shards of one job (identity, item list, item and shard
counts, each index once, no item twice), sums them into one summary (--summary, else -o
OUTDIR/npt-batch-summary.json, else beside the first summary) and exits 1 when a shard is missing
or incomplete (`complete: false`) or any item failed.")]
pub struct Args {
    /// Identity mesh (.obj, .gltf, .glb).
    #[arg(long, required_unless_present = "merge")]
    pub identity: Option<PathBuf>,
    /// Pose sources: files, folders (their mesh files: .obj, .gltf, .glb) or glob patterns
    /// ('poses/walk_*'; like folders, they take mesh files only).
    #[arg(long, num_args = 1.., required_unless_present = "merge")]
    pub poses: Vec<PathBuf>,
    /// Output folder (created). With --merge: where the merged summary goes.
    #[arg(short, long, required_unless_present = "merge")]
    pub output: Option<PathBuf>,
    /// Output file type.
    #[arg(long, default_value = "glb", value_parser = ["obj", "glb", "gltf"])]
    pub format: String,
    /// Look into sub-folders of folder arguments too (a linked folder once; one that cannot be
    /// listed is reported in the summary and fails the job, the rest still runs).
    #[arg(long)]
    pub recursive: bool,
    /// Replace outputs that exist (default: skip them).
    #[arg(long)]
    pub overwrite: bool,
    /// For animations: one file per frame in a folder instead of one animated file.
    #[arg(long)]
    pub split: bool,
    /// Run shard I of N (0-based): every N-th item starting at I, after sorting by path; `auto`:
    /// I and N from a Slurm array job or a Kubernetes Indexed Job (see below).
    #[arg(long, value_name = "I/N|auto", value_parser = shard::parse_shard_arg)]
    pub shard: Option<ShardArg>,
    /// The number of shards, for `--shard auto` where the scheduler does not say it (Kubernetes)
    /// or the array is not the whole job (Slurm).
    #[arg(long, value_name = "N", requires = "shard", value_parser = shard::parse_count)]
    pub shards: Option<usize>,
    /// Merge these shard summaries (npt-batch-summary-shard-I-of-N.json) into one report instead
    /// of running anything.
    #[arg(long, value_name = "SUMMARY", num_args = 1.., conflicts_with_all = ["identity", "poses", "shard"])]
    pub merge: Vec<PathBuf>,
    /// Where the JSON summary goes (default: OUTDIR/npt-batch-summary[-shard-I-of-N].json; with
    /// --merge, OUTDIR/npt-batch-summary.json with OUTDIR from -o or the first summary's folder).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    #[command(flatten)]
    pub progress: ProgressArgs,
    #[command(flatten)]
    pub job: JobArgs,
}
