//! Built-in samples from the body kit: any body in any stored pose, and the benchmark's pairs, for
//! which the ground truth (the identity's body in the pose) is known.

use crate::inputs::{Input, KitBody};
use npt_body::{Kit, KitError, PoseRef, PoseSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What the kit lists in the UI pick: the identity body (and its own pose), and the body that
/// shows the pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KitSelection {
    pub identity: KitBody,
    pub pose: KitBody,
}

impl KitSelection {
    /// The pose the transfer should put the identity in, when the pose body has one.
    pub fn target_pose(&self) -> Option<PoseRef> {
        self.pose.pose
    }
}

/// A kit sample ready to show: both inputs and the ground truth when the pair has one.
pub struct SamplePair {
    pub selection: KitSelection,
    pub pose: Input,
    pub identity: Input,
}

#[derive(Clone)]
pub struct Samples {
    pub kit: Arc<Kit>,
    pub path: PathBuf,
}

impl Samples {
    /// Loads `explicit`, else the kit found where `npt` finds it ([`npt_runtime::locate_kit`]).
    pub fn load(explicit: Option<&Path>) -> Result<Self, String> {
        let path = npt_runtime::locate_kit(explicit).map_err(|e| e.to_string())?;
        let kit = Kit::load(&path)
            .map_err(|e| format!("body kit {}: {}", path.display(), crate::worker::chain(&e)))?;
        Ok(Self {
            kit: Arc::new(kit),
            path,
        })
    }

    /// "body 12 (test)" for the lists.
    pub fn body_label(&self, identity: usize) -> String {
        let set = npt_body::IDENTITY_SETS
            .iter()
            .find(|s| {
                self.kit
                    .identity_set(s)
                    .is_some_and(|ids| ids.contains(&identity))
            })
            .copied()
            .unwrap_or("?");
        format!("body {identity} ({set})")
    }

    pub fn pose_label(pose: Option<PoseRef>) -> String {
        match pose {
            Some(p) => format!("{} pose {}", p.set.as_str(), p.index),
            None => "rest shape".into(),
        }
    }

    pub fn body(&self, body: KitBody) -> Result<Input, KitError> {
        let mesh = match body.pose {
            Some(p) => self.kit.posed(body.identity, p)?,
            None => self.kit.rest(body.identity)?,
        };
        Ok(Input {
            mesh,
            label: format!(
                "kit {}, {}",
                self.body_label(body.identity),
                Self::pose_label(body.pose)
            ),
            kit: Some(body),
            up: npt_mesh::UpAxis::Z,
        })
    }

    pub fn pair(&self, selection: KitSelection) -> Result<SamplePair, KitError> {
        Ok(SamplePair {
            selection,
            pose: self.body(selection.pose)?,
            identity: self.body(selection.identity)?,
        })
    }

    /// Benchmark pair `index` (wrapped into range).
    pub fn benchmark_selection(&self, index: usize) -> Option<KitSelection> {
        let pairs = self.kit.benchmark();
        let p = pairs.get(index % pairs.len().max(1))?;
        Some(KitSelection {
            identity: KitBody {
                identity: p.identity,
                pose: Some(p.identity_pose),
            },
            pose: KitBody {
                identity: p.pose_identity,
                pose: Some(p.pose),
            },
        })
    }

    /// The identity's body in the selection's pose: what a perfect transfer would output, in the
    /// kit's vertex order (which every kit mesh shares).
    pub fn ground_truth(
        &self,
        selection: KitSelection,
    ) -> Option<Result<Vec<glam::Vec3>, KitError>> {
        let pose = selection.target_pose()?;
        Some(
            self.kit
                .posed(selection.identity.identity, pose)
                .map(|m| m.positions),
        )
    }

    pub fn pose_sets(&self) -> impl Iterator<Item = (PoseSet, usize)> + '_ {
        PoseSet::ALL
            .into_iter()
            .map(|s| (s, self.kit.pose_set_len(s)))
            .filter(|(_, n)| *n > 0)
    }
}
