//! The kit's `benchmark` table read into pairs, every index checked against the kit's sizes.

use crate::benchmark::{BenchmarkPair, BenchmarkSet, PoseRef, PoseSet};
use crate::error::KitError;

/// Parses the `benchmark` table ([n, 7] rows: set, identity, identity_pose set/index, pose_identity,
/// pose set/index), checking every index against the kit's sizes.
pub(crate) fn parse_table(
    rows: &[i32],
    identity_count: usize,
    pose_len: impl Fn(PoseSet) -> usize,
) -> Result<Vec<BenchmarkPair>, KitError> {
    const NAME: &str = "benchmark";
    let index = |v: i32, bound: usize, what: &str| -> Result<usize, KitError> {
        usize::try_from(v)
            .ok()
            .filter(|&i| i < bound)
            .ok_or_else(|| {
                KitError::invalid(NAME, format!("{what} {v} is out of range (< {bound})"))
            })
    };
    let pose = |s: i32, i: i32| -> Result<PoseRef, KitError> {
        let set = PoseSet::from_code(s)
            .ok_or_else(|| KitError::invalid(NAME, format!("unknown pose set code {s}")))?;
        Ok(PoseRef::new(set, index(i, pose_len(set), set.as_str())?))
    };
    rows.chunks_exact(7)
        .map(|r| {
            Ok(BenchmarkPair {
                set: BenchmarkSet::from_code(r[0]).ok_or_else(|| {
                    KitError::invalid(NAME, format!("unknown benchmark set code {}", r[0]))
                })?,
                identity: index(r[1], identity_count, "identity")?,
                identity_pose: pose(r[2], r[3])?,
                pose_identity: index(r[4], identity_count, "pose identity")?,
                pose: pose(r[5], r[6])?,
            })
        })
        .collect()
}
