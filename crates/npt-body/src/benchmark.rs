//! Pose-set references and the benchmark manifest's types (read from the kit by `manifest`).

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

    pub(crate) fn from_code(code: i32) -> Option<Self> {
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
