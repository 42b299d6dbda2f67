//! Pose-set references and the benchmark manifest.

use crate::error::KitError;

/// The kit's pose sets, in the order of their codes in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PoseSet {
    /// 400 protocol poses, the training poses of the paper's protocol.
    Seen,
    /// Protocol poses never used in training.
    Unseen,
    /// Poses from the wide distribution (spine, neck, head, larger limb ranges, finger curls).
    WideUnseen,
    /// Extra training poses, protocol and wide mixed.
    TrainExt,
}

impl PoseSet {
    pub const ALL: [PoseSet; 4] = [Self::Seen, Self::Unseen, Self::WideUnseen, Self::TrainExt];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Seen => "seen",
            Self::Unseen => "unseen",
            Self::WideUnseen => "wide_unseen",
            Self::TrainExt => "train_ext",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.as_str() == name)
    }

    pub(crate) fn code(self) -> usize {
        self as usize
    }

    pub(crate) fn from_code(code: i32) -> Option<Self> {
        usize::try_from(code)
            .ok()
            .and_then(|c| Self::ALL.get(c).copied())
    }
}

/// One pose of one pose set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PoseRef {
    pub set: PoseSet,
    pub index: usize,
}

impl PoseRef {
    pub fn new(set: PoseSet, index: usize) -> Self {
        Self { set, index }
    }
}

/// The sampler that made a pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PoseKind {
    /// The reference's joint ranges.
    ProtocolBent,
    /// The reference's "straight" variant: hips abduct at most 5 degrees, knees bend at most 10.
    ProtocolStraight,
    /// The wide distribution.
    Wide,
}

impl PoseKind {
    pub(crate) fn from_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(Self::ProtocolBent),
            1 => Some(Self::ProtocolStraight),
            2 => Some(Self::Wide),
            _ => None,
        }
    }
}

/// The three benchmark sets (72 pairs each).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BenchmarkSet {
    Seen,
    Unseen,
    WideUnseen,
}

impl BenchmarkSet {
    pub const ALL: [BenchmarkSet; 3] = [Self::Seen, Self::Unseen, Self::WideUnseen];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Seen => "seen",
            Self::Unseen => "unseen",
            Self::WideUnseen => "wide_unseen",
        }
    }

    fn from_code(code: i32) -> Option<Self> {
        usize::try_from(code)
            .ok()
            .and_then(|c| Self::ALL.get(c).copied())
    }
}

/// One benchmark pair. The identity mesh is `identity` in `identity_pose`; the pose mesh is
/// `pose_identity` in `pose`; the ground truth is `identity` in `pose`; Deformation Transfer's third
/// mesh is `pose_identity` in `identity_pose`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BenchmarkPair {
    pub set: BenchmarkSet,
    pub identity: usize,
    pub identity_pose: PoseRef,
    pub pose_identity: usize,
    pub pose: PoseRef,
}

impl BenchmarkPair {
    pub fn ground_truth(&self) -> (usize, PoseRef) {
        (self.identity, self.pose)
    }

    pub fn third_mesh(&self) -> (usize, PoseRef) {
        (self.pose_identity, self.identity_pose)
    }
}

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
