//! Sharding for `npt batch` on a cluster: which share of the job this process runs (`--shard I/N`,
//! or `--shard auto`: the shard from a Slurm array job's or a Kubernetes Indexed Job's
//! environment), and the fingerprint of the job's item list that its shards agree on.
//!
//! The rule that matters: a job's shards must be exactly 0..N-1, each once, or items are silently
//! never run. Each shard can only check its own index; `--merge` (`merge.rs`) checks the whole set.

use anyhow::{bail, Result};
use std::path::Path;

/// Shard `index` of `count` (0 <= index < count).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// `--shard`: an explicit `I/N`, or `auto` (from the scheduler's environment).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardArg {
    Auto,
    Fixed(Shard),
}

pub fn parse_shard_arg(s: &str) -> Result<ShardArg, String> {
    if s.trim().eq_ignore_ascii_case("auto") {
        return Ok(ShardArg::Auto);
    }
    parse_shard(s)
        .map(ShardArg::Fixed)
        .map_err(|e| format!("{e} (or auto)"))
}

/// `I/N`, as `--shard` takes it and summaries record it.
pub fn parse_shard(s: &str) -> Result<Shard, String> {
    let (i, n) = s.split_once('/').ok_or("expected I/N, e.g. 0/4")?;
    let index: usize = i
        .trim()
        .parse()
        .map_err(|_| format!("{i:?} is not a number"))?;
    let count: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("{n:?} is not a number"))?;
    if count == 0 || index >= count {
        return Err(format!("shard {index}/{count}: need 0 <= I < N"));
    }
    Ok(Shard { index, count })
}

/// `--shards N`: at least 1.
pub fn parse_count(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(0) => Err("need at least 1 shard".into()),
        Ok(n) => Ok(n),
        Err(_) => Err(format!("{s:?} is not a number")),
    }
}

/// The variables `--shard auto` reads (named in its errors).
pub const SLURM_VARS: [&str; 5] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_MAX",
    "SLURM_ARRAY_TASK_STEP",
];
pub const KUBERNETES_VAR: &str = "JOB_COMPLETION_INDEX";

/// The shard this process runs, and for `auto` the line saying where it came from. `var` reads
/// an environment variable (the process environment in `npt batch`, a map in tests).
pub fn resolve(
    arg: Option<ShardArg>,
    shards: Option<usize>,
    var: &dyn Fn(&str) -> Option<String>,
) -> Result<Option<(Shard, Option<String>)>> {
    match arg {
        None => {
            if let Some(n) = shards {
                bail!("--shards {n} goes with --shard auto");
            }
            Ok(None)
        }
        Some(ShardArg::Fixed(s)) => {
            // The explicit shard wins over the environment; a --shards that contradicts it is a
            // mistake in a job script, not something to pick a side on.
            if let Some(n) = shards.filter(|&n| n != s.count) {
                bail!("--shard {s} and --shards {n} disagree on the number of shards");
            }
            Ok(Some((s, None)))
        }
        Some(ShardArg::Auto) => {
            let (s, note) = from_env(var, shards)?;
            Ok(Some((s, Some(note))))
        }
    }
}

/// `--shard auto`: the shard from a Slurm array job or a Kubernetes Indexed Job.
///
/// Slurm: index = SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN (0 when unset), count =
/// SLURM_ARRAY_TASK_COUNT, and the array must be contiguous (step 1, COUNT = MAX - MIN + 1):
/// with `--array=0-15:2` or a list, ID - MIN would leave gaps, and the items of the gaps would
/// never run. With `--shards N` and an array that is not exactly N contiguous tasks (a rerun of
/// chosen shards, `--array=3,7`), the array ID itself is the shard index.
///
/// Kubernetes: index = JOB_COMPLETION_INDEX, count = `--shards N` (required: Kubernetes does not
/// export the Job's completion count).
pub fn from_env(
    var: &dyn Fn(&str) -> Option<String>,
    shards: Option<usize>,
) -> Result<(Shard, String)> {
    // Unset and empty are the same: some launchers export empty variables for non-array jobs.
    let get = |k: &str| var(k).filter(|v| !v.trim().is_empty());
    let num = |k: &str| -> Result<Option<usize>> {
        get(k)
            .map(|v| {
                v.trim()
                    .parse::<usize>()
                    .map_err(|_| anyhow::anyhow!("{k}={v:?} is not a number"))
            })
            .transpose()
    };
    let slurm = get(SLURM_VARS[0]).is_some();
    let kube = get(KUBERNETES_VAR).is_some();
    match (slurm, kube) {
        (true, true) => bail!(
            "--shard auto: both {} and {KUBERNETES_VAR} are set, so which scheduler runs this is \
             unclear; pass --shard I/N",
            SLURM_VARS[0]
        ),
        (true, false) => {
            let [id, count, min, max, step] = SLURM_VARS.map(num);
            slurm_shard(id?.unwrap_or_default(), count?, min?, max?, step?, shards)
        }
        (false, true) => {
            let index = num(KUBERNETES_VAR)?.unwrap_or_default();
            let Some(count) = shards else {
                bail!(
                    "--shard auto: {KUBERNETES_VAR}={index} (a Kubernetes Indexed Job) gives the \
                     index but not the number of shards: pass --shards N with N the Job's \
                     spec.completions"
                );
            };
            if index >= count {
                bail!("--shard auto: {KUBERNETES_VAR}={index} is out of range for --shards {count} (0 to {})", count - 1);
            }
            let note = format!("from Kubernetes ({KUBERNETES_VAR}={index}, --shards {count})");
            Ok((Shard { index, count }, note))
        }
        (false, false) => {
            let hint = if get("SLURM_JOB_ID").is_some() {
                " (SLURM_JOB_ID is set: this is a Slurm job, but not an array job; submit it \
                 with sbatch --array=0-<N-1>)"
            } else {
                ""
            };
            bail!(
                "--shard auto: no scheduler's shard found{hint}; looked for a Slurm array job \
                 ({}) and a Kubernetes Indexed Job ({KUBERNETES_VAR}, with --shards N); pass \
                 --shard I/N otherwise",
                SLURM_VARS.join(", ")
            )
        }
    }
}

fn slurm_shard(
    id: usize,
    count: Option<usize>,
    min: Option<usize>,
    max: Option<usize>,
    step: Option<usize>,
    shards: Option<usize>,
) -> Result<(Shard, String)> {
    let lo = min.unwrap_or(0);
    let mut seen = vec![format!("SLURM_ARRAY_TASK_ID={id}")];
    seen.push(match min {
        Some(m) => format!("SLURM_ARRAY_TASK_MIN={m}"),
        None => "SLURM_ARRAY_TASK_MIN unset, taken as 0".into(),
    });
    if let Some(c) = count {
        seen.push(format!("SLURM_ARRAY_TASK_COUNT={c}"));
    }
    // What Slurm says about the array as a whole: contiguous means every ID from MIN to MAX is
    // a task. (A list such as --array=1,3,7 shows as COUNT < MAX - MIN + 1 whatever its STEP.)
    let contiguous = step.is_none_or(|s| s == 1)
        && match (min, max, count) {
            (Some(lo), Some(hi), Some(c)) => hi >= lo && hi - lo + 1 == c,
            _ => true,
        };
    let gaps = || match (step, min, max, count) {
        (Some(s), _, _, _) if s != 1 => format!("SLURM_ARRAY_TASK_STEP={s}"),
        (_, Some(lo), Some(hi), Some(c)) => {
            format!(
                "SLURM_ARRAY_TASK_MIN={lo}, SLURM_ARRAY_TASK_MAX={hi}, SLURM_ARRAY_TASK_COUNT={c}"
            )
        }
        _ => "the array's variables".into(),
    };
    if id < lo {
        bail!("--shard auto: SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={lo}");
    }
    let (index, count) = match shards {
        // The array as a whole is the job: its tasks in order are the shards.
        None => {
            let Some(c) = count else {
                bail!(
                    "--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not, \
                     so the number of shards is unknown: pass --shards N"
                );
            };
            if !contiguous {
                bail!(
                    "--shard auto: this Slurm array has gaps ({}): numbering its tasks from \
                     SLURM_ARRAY_TASK_MIN would leave shards nobody runs, and their items would \
                     be skipped. Submit a contiguous array (--array=0-{}), or pass --shards N to \
                     take each array ID as the shard index itself (to rerun chosen shards: \
                     --array=3,7 --shards 16)",
                    gaps(),
                    c.saturating_sub(1)
                );
            }
            (id - lo, c)
        }
        // Exactly N contiguous tasks: the same as without --shards, which only confirms N.
        Some(n) if contiguous && count == Some(n) => {
            seen.push(format!("--shards {n}"));
            (id - lo, n)
        }
        // Anything else (a rerun of some shards, a job split over several arrays): the ID is
        // the shard index. Shards nobody runs then show as missing in `npt batch --merge`.
        Some(n) => {
            seen = vec![
                format!("SLURM_ARRAY_TASK_ID={id} taken as the shard index, as the array is not {n} contiguous tasks"),
                format!("--shards {n}"),
            ];
            if id >= n {
                bail!(
                    "--shard auto: SLURM_ARRAY_TASK_ID={id} is out of range for --shards {n}: \
                     when the array is not exactly {n} contiguous tasks, each array ID is the \
                     shard index itself (0 to {})",
                    n - 1
                );
            }
            (id, n)
        }
    };
    if index >= count {
        bail!(
            "--shard auto: SLURM_ARRAY_TASK_ID={id} gives shard {index}, out of range for \
             {count} shard(s) ({})",
            seen.join(", ")
        );
    }
    Ok((
        Shard { index, count },
        format!("from Slurm ({})", seen.join(", ")),
    ))
}

/// FNV-1a (64 bits) of the whole job's sorted input list: shards of one job agree on it, so
/// `--merge` can tell a shard of another job, or of the same folder after files changed, whose
/// every-N-th split would not fit the others'. (Own code, not `std`'s hasher: it must not change
/// between builds.)
pub fn fingerprint<'a>(inputs: impl IntoIterator<Item = &'a Path>) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for p in inputs {
        eat(p.to_string_lossy().as_bytes());
        eat(&[0]);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let map: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| map.get(k).cloned()
    }

    fn slurm(
        id: usize,
        min: usize,
        max: usize,
        step: usize,
        count: usize,
    ) -> impl Fn(&str) -> Option<String> {
        let (id, min, max, step, count) = (
            id.to_string(),
            min.to_string(),
            max.to_string(),
            step.to_string(),
            count.to_string(),
        );
        env(&[
            ("SLURM_JOB_ID", "77"),
            ("SLURM_ARRAY_TASK_ID", &id),
            ("SLURM_ARRAY_TASK_MIN", &min),
            ("SLURM_ARRAY_TASK_MAX", &max),
            ("SLURM_ARRAY_TASK_STEP", &step),
            ("SLURM_ARRAY_TASK_COUNT", &count),
        ])
    }

    fn auto(var: &dyn Fn(&str) -> Option<String>, shards: Option<usize>) -> Result<Shard, String> {
        from_env(var, shards)
            .map(|(s, _)| s)
            .map_err(|e| format!("{e:#}"))
    }

    fn sh(index: usize, count: usize) -> Shard {
        Shard { index, count }
    }

    #[test]
    fn shards_parse_and_reject_nonsense() {
        assert_eq!(parse_shard("2/5"), Ok(sh(2, 5)));
        assert!(parse_shard("5/5").is_err());
        assert!(parse_shard("1/0").is_err());
        assert!(parse_shard("x").is_err());
        assert_eq!(parse_shard_arg("auto"), Ok(ShardArg::Auto));
        assert_eq!(parse_shard_arg("0/1"), Ok(ShardArg::Fixed(sh(0, 1))));
        assert!(parse_shard_arg("automatic").is_err());
        assert!(parse_count("0").is_err());
        assert_eq!(parse_count("16"), Ok(16));
    }

    #[test]
    fn slurm_arrays_number_shards_from_their_first_id() {
        // --array=1-16, task 4: shard 3 of 16.
        let (s, note) = from_env(&slurm(4, 1, 16, 1, 16), None).unwrap();
        assert_eq!(s, sh(3, 16));
        assert_eq!(
            note,
            "from Slurm (SLURM_ARRAY_TASK_ID=4, SLURM_ARRAY_TASK_MIN=1, SLURM_ARRAY_TASK_COUNT=16)"
        );
        assert_eq!(auto(&slurm(0, 0, 15, 1, 16), None), Ok(sh(0, 16)));
        assert_eq!(auto(&slurm(15, 0, 15, 1, 16), None), Ok(sh(15, 16)));
        // Only ID and COUNT (MIN taken as 0, and said so).
        let v = env(&[
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        let (s, note) = from_env(&v, None).unwrap();
        assert_eq!(s, sh(2, 3));
        assert!(note.contains("MIN unset, taken as 0"), "{note}");
        // --shards that matches the array only confirms it.
        assert_eq!(auto(&slurm(4, 1, 16, 1, 16), Some(16)), Ok(sh(3, 16)));
    }

    #[test]
    fn slurm_arrays_with_gaps_are_refused_unless_ids_are_shard_indices() {
        // --array=0-15:2: MIN 0, MAX 14, STEP 2, COUNT 8.
        let e = auto(&slurm(6, 0, 14, 2, 8), None).unwrap_err();
        assert!(e.contains("SLURM_ARRAY_TASK_STEP=2"), "{e}");
        assert!(e.contains("--shards N"), "{e}");
        // --array=1,3,7: a list, whatever STEP says.
        let e = auto(&slurm(3, 1, 7, 1, 3), None).unwrap_err();
        assert!(e.contains("has gaps"), "{e}");
        // With --shards, the ID is the shard index: rerunning shards 3 and 7 of 16.
        assert_eq!(auto(&slurm(7, 3, 7, 4, 2), Some(16)), Ok(sh(7, 16)));
        assert_eq!(auto(&slurm(6, 0, 14, 2, 8), Some(16)), Ok(sh(6, 16)));
        // A contiguous rerun of shards 3-5 of 16: the IDs, not ID - MIN.
        assert_eq!(auto(&slurm(4, 3, 5, 1, 3), Some(16)), Ok(sh(4, 16)));
        let e = auto(&slurm(14, 0, 14, 2, 8), Some(8)).unwrap_err();
        assert!(e.contains("out of range for --shards 8"), "{e}");
    }

    #[test]
    fn slurm_out_of_range_and_unknown_counts_are_errors() {
        // COUNT says 4 but the ID is past it (variables that disagree).
        let v = env(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert!(auto(&v, None).unwrap_err().contains("out of range"));
        let v = env(&[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_MIN", "2")]);
        assert!(auto(&v, Some(4)).unwrap_err().contains("below"));
        let v = env(&[("SLURM_ARRAY_TASK_ID", "1")]);
        assert!(auto(&v, None).unwrap_err().contains("--shards N"));
        assert_eq!(auto(&v, Some(4)), Ok(sh(1, 4)));
        let v = env(&[
            ("SLURM_ARRAY_TASK_ID", "x"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert!(auto(&v, None).unwrap_err().contains("not a number"));
    }

    #[test]
    fn kubernetes_needs_shards() {
        let v = env(&[("JOB_COMPLETION_INDEX", "3")]);
        let e = auto(&v, None).unwrap_err();
        assert!(e.contains("--shards N"), "{e}");
        let (s, note) = from_env(&v, Some(16)).unwrap();
        assert_eq!(s, sh(3, 16));
        assert_eq!(
            note,
            "from Kubernetes (JOB_COMPLETION_INDEX=3, --shards 16)"
        );
        assert!(auto(&v, Some(3)).unwrap_err().contains("out of range"));
    }

    #[test]
    fn no_scheduler_or_two_are_errors_naming_the_variables() {
        let e = auto(&env(&[("SLURM_ARRAY_TASK_ID", "")]), Some(4)).unwrap_err();
        for k in SLURM_VARS.iter().chain([&KUBERNETES_VAR]) {
            assert!(e.contains(k), "{e}");
        }
        let e = auto(&env(&[("SLURM_JOB_ID", "5")]), None).unwrap_err();
        assert!(e.contains("not an array job"), "{e}");
        let both = env(&[
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
            ("JOB_COMPLETION_INDEX", "0"),
        ]);
        assert!(auto(&both, Some(2)).unwrap_err().contains("both"));
    }

    #[test]
    fn an_explicit_shard_wins_over_the_environment() {
        let v = slurm(4, 1, 16, 1, 16);
        let r = resolve(Some(ShardArg::Fixed(sh(1, 2))), None, &v).unwrap();
        assert_eq!(r, Some((sh(1, 2), None)));
        assert!(resolve(Some(ShardArg::Fixed(sh(1, 2))), Some(3), &v).is_err());
        assert!(resolve(Some(ShardArg::Fixed(sh(1, 2))), Some(2), &v).is_ok());
        assert_eq!(resolve(None, None, &v).unwrap(), None);
        assert!(resolve(None, Some(2), &v).is_err());
        let r = resolve(Some(ShardArg::Auto), None, &v).unwrap();
        assert_eq!(r.map(|r| r.0), Some(sh(3, 16)));
    }
}
