//! Which kind of network a weights file holds: the pose-transfer network (NPT, [`crate::Weights`]) or
//! the correspondence network ([`super::CorrWeights`]). Each loader refuses the other's files with
//! [`crate::WeightsError::WrongNetwork`], so a file given in the wrong place is named for what it is.
//! Telling them apart from a file is [`super::network_kind`].

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NetworkKind {
    /// Neural Pose Transfer: its config has a `variant` and no `architecture`.
    Npt,
    /// The correspondence network: its config's `architecture` is `corr-v1` or `corr-v2`.
    Corr,
}

impl std::fmt::Display for NetworkKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            NetworkKind::Npt => "a pose-transfer (NPT) network",
            NetworkKind::Corr => "a correspondence network (corr-v1/corr-v2)",
        })
    }
}
