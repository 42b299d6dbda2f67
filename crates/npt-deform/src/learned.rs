//! Transfer through a learned correspondence, for meshes that share nothing (vertex order,
//! density, proportions): the correspondence network ([`npt_core::corr`]) maps every vertex of
//! each mesh to a canonical body coordinate, each identity vertex is matched to the pose vertices
//! nearest it in that space ([`match_canonical`]), and rotation transfer ([`crate::rotation`])
//! turns the identity's own surface to follow the matched points. Vertices whose match is
//! doubtful (far in canonical space) take their rotations from their neighbours and, when a
//! fallback is given (the network's result), are placed by it instead.
//!
//! The identity's canonical coordinates are computed once; a pose source is matched once, on its
//! first frame, and the same blend is applied to every frame (frames of one animation share their
//! vertices), which also keeps the correspondence steady over time.

use crate::error::DeformError;
use crate::rotation::{RotationOptions, RotationTransfer};
use glam::Vec3;
use npt_core::corr::CorrBackend;
use npt_core::correspondence::{match_canonical, match_joint, pose_in_identity_frame, Matches};
use npt_core::transfer::{Placement, TransferOptions};
use npt_core::BackendError;
use npt_geom::facing::Facing;
use npt_mesh::UpAxis;
use rayon::prelude::*;

/// Canonical distance (metres of the kit template) up to which a match is sure; confidence falls
/// to 0 at three times it ([`Matches::confidence`]).
pub const DEFAULT_SURE: f32 = 0.03;

/// Rounds of joint matching after the first transfer ([`LearnedTransfer::sharpen`]): none. With
/// the corr-v1 network on the first 3 benchmark pairs per set (`npt eval --limit 3 --no-density
/// --corr-rounds R`), 1-4 rounds moved PMD x1e-4 from 20.0 / 13.9 / 178 to 19-22 / 14-19 /
/// 115-138 (seen / unseen / wide): no steady gain.
pub const DEFAULT_ROUNDS: usize = 0;

/// Rotation transfer's options on the learned route: the widest neighbourhood (3 rings), which
/// averages a learned correspondence's errors over more vertices. On the first 4 benchmark pairs
/// per set with corr-v1 (`npt eval --limit 4 --no-density --no-refine --corr-rings R
/// --corr-smoothing S`), PMD x1e-4 seen / unseen / wide: 2 rings 25.0 / 13.6 / 146, 3 rings
/// 22.0 / 13.1 / 133 (smoothing 5; smoothing 0.5 was worse on seen at every ring count).
pub fn rotation_options() -> RotationOptions {
    RotationOptions {
        rings: DEFAULT_RINGS,
        ..RotationOptions::default()
    }
}

/// The learned route's rotation neighbourhood, in rings (see [`rotation_options`]). Wider rings
/// trade wide poses for the others: corr-r2, first 8 benchmark pairs per set (`npt eval --limit 8
/// --no-density --corr-rings R`), learned row PMD x1e-4 seen / unseen / wide and seen edge
/// distortion: 3 rings 17.41 / 14.31 / 55.22, 0.066; 4 rings 15.99 / 13.89 / 57.00, 0.057; 5 rings
/// 14.84 / 13.57 / 60.43, 0.051; 6 rings 13.87 / 13.22 / 61.56, 0.047. No ring count wins every
/// set, so the earlier choice stays.
pub const DEFAULT_RINGS: usize = 3;

/// Rounds of residual re-weighting ([`LearnedTransfer::reweight`]): none. With corr-r2 on the
/// first 8 benchmark pairs per set (`npt eval --limit 8 --no-density --corr-robust R
/// --corr-robust-scale S`), PMD x1e-4 seen / unseen / wide of the learned row went from
/// 17.41 / 14.31 / 55.22 to 18.88 / 14.40 / 63.08 (1 round, scale 3), 18.81 / 13.68 / 75.80 (2, 3)
/// and 30.98 / 21.42 / 149.03 (2, 2): a wrong part is as consistent as a right one, and what
/// re-weighting takes away is mostly right matches of the parts that bend most.
pub const DEFAULT_ROBUST_ROUNDS: usize = 0;

/// Residual, as a multiple of the median residual, at which re-weighting halves a match's
/// confidence ([`LearnedTransfer::reweight`]).
pub const DEFAULT_ROBUST_SCALE: f32 = 3.0;

/// Weight of the canonical coordinate against position in joint matching.
pub const DEFAULT_JOINT_WEIGHT: f32 = 1.0;

#[derive(Debug, thiserror::Error)]
pub enum LearnedError {
    #[error("correspondence network: {0}")]
    Network(#[from] BackendError),
    #[error(transparent)]
    Deform(#[from] DeformError),
    #[error("the correspondence network gave {got} coordinates for a mesh of {expected} vertices")]
    Output { got: usize, expected: usize },
    #[error("no match: the correspondence network's coordinates are empty or not finite")]
    NoMatch,
    #[error("frame {frame} has {got} vertices, the matched pose mesh {expected}")]
    FrameSize {
        frame: usize,
        got: usize,
        expected: usize,
    },
    #[error("{got} fallback frames for {expected} frames")]
    FallbackCount { got: usize, expected: usize },
}

/// The meshes' points in the correspondence network's frame (bounding-box centred, kit up axis
/// and facing; scaled only when implausibly sized), as `transfer_with` places them for NPT.
fn placed(points: &[Vec3], up: UpAxis, opts: &TransferOptions, facing: Facing) -> Vec<Vec3> {
    Placement::new(points, up, opts.scale)
        .facing(facing)
        .to_network(points)
}

/// Learned-correspondence transfer onto one identity: its rotation transfer factored and its
/// canonical coordinates computed once, reused for every pose source and frame.
pub struct LearnedTransfer {
    rotation: RotationTransfer,
    identity: Vec<Vec3>,
    canonical: Vec<Vec3>,
    /// [`DEFAULT_SURE`] unless set.
    pub sure: f32,
}

/// One pose source matched to the identity.
#[derive(Debug, Clone)]
pub struct PoseMatch {
    pub matches: Matches,
    /// The pose mesh's canonical coordinates (its vertex order).
    pub pose_canonical: Vec<Vec3>,
    /// Per identity vertex, from the canonical distance.
    pub confidence: Vec<f32>,
}

impl PoseMatch {
    /// Share of identity vertices matched with full confidence.
    pub fn sure_share(&self) -> f64 {
        let n = self.confidence.len().max(1);
        self.confidence.iter().filter(|&&c| c >= 1.0).count() as f64 / n as f64
    }
}

fn canonical_of(corr: &mut dyn CorrBackend, points: Vec<Vec3>) -> Result<Vec<Vec3>, LearnedError> {
    let expected = points.len();
    let out = corr
        .canonical(&[&points])?
        .into_iter()
        .next()
        .unwrap_or_default();
    if out.len() != expected {
        return Err(LearnedError::Output {
            got: out.len(),
            expected,
        });
    }
    Ok(out)
}

impl LearnedTransfer {
    /// Factors rotation transfer onto the identity and runs the correspondence network on it,
    /// placed as `opts` says (its up axis, facing and scale).
    pub fn new(
        corr: &mut dyn CorrBackend,
        identity: &[Vec3],
        triangles: &[[u32; 3]],
        opts: &TransferOptions,
        rotation: RotationOptions,
    ) -> Result<Self, LearnedError> {
        let rotation = RotationTransfer::new(identity, triangles, rotation)?;
        let canonical = canonical_of(
            corr,
            placed(identity, opts.identity_up, opts, opts.identity_facing),
        )?;
        Ok(Self {
            rotation,
            identity: identity.to_vec(),
            canonical,
            sure: DEFAULT_SURE,
        })
    }

    /// The identity's canonical coordinates (network frame of the template).
    pub fn identity_canonical(&self) -> &[Vec3] {
        &self.canonical
    }

    /// Matches a pose mesh (one frame of a source, placed as `opts` says) to the identity.
    pub fn match_pose(
        &self,
        corr: &mut dyn CorrBackend,
        pose: &[Vec3],
        opts: &TransferOptions,
    ) -> Result<PoseMatch, LearnedError> {
        let pose_canonical =
            canonical_of(corr, placed(pose, opts.pose_up, opts, opts.pose_facing))?;
        let matches =
            match_canonical(&self.canonical, &pose_canonical).ok_or(LearnedError::NoMatch)?;
        let confidence = matches.confidence(self.sure);
        Ok(PoseMatch {
            matches,
            pose_canonical,
            confidence,
        })
    }

    /// Sharpens a match on one frame of its pose source, `rounds` times: the identity is
    /// transferred with the current match, then each vertex is matched again in the joint space
    /// of that result's position and its canonical coordinate ([`match_joint`], canonical
    /// coordinates weighted by `weight`). Confidences are kept.
    pub fn sharpen(
        &self,
        matched: PoseMatch,
        frame: &[Vec3],
        opts: &TransferOptions,
        rounds: usize,
        weight: f32,
    ) -> Result<PoseMatch, LearnedError> {
        self.sharpen_from(matched, None, frame, opts, rounds, weight)
    }

    /// [`Self::sharpen`], the first round matching from `guess` (the identity placed on this
    /// frame by other means, e.g. the network's result, in the identity's frame and order)
    /// instead of a transfer with the current match.
    pub fn sharpen_from(
        &self,
        matched: PoseMatch,
        guess: Option<&[Vec3]>,
        frame: &[Vec3],
        opts: &TransferOptions,
        rounds: usize,
        weight: f32,
    ) -> Result<PoseMatch, LearnedError> {
        let placed = pose_in_identity_frame(&self.identity, frame, opts)?;
        let mut m = matched;
        for round in 0..rounds {
            let guess = match guess.filter(|_| round == 0) {
                Some(g) => g.to_vec(),
                None => self.transfer_many(&m, &[frame], opts, None)?.remove(0),
            };
            m.matches = match_joint(&guess, &self.canonical, &placed, &m.pose_canonical, weight)
                .ok_or(LearnedError::NoMatch)?;
        }
        Ok(m)
    }

    /// Lowers the confidence of matches the transfer will not follow, `rounds` times: the
    /// identity is transferred onto `frame` with the current confidences, and each vertex's
    /// confidence becomes its canonical one times `1 / (1 + (r / s)^2)`, `r` the distance from
    /// the result to its target and `s` = `scale` x the median of those distances. The median is
    /// what two different bodies' shapes leave between them; a match several times further off
    /// is a part matched to the wrong place (a hand on a hip), whose rotations are not to be
    /// trusted: under the threshold it takes them from its neighbours (iteratively re-weighted
    /// least squares with a Cauchy weight).
    pub fn reweight(
        &self,
        matched: PoseMatch,
        frame: &[Vec3],
        opts: &TransferOptions,
        rounds: usize,
        scale: f32,
    ) -> Result<PoseMatch, LearnedError> {
        if rounds == 0 {
            return Ok(matched);
        }
        let placed = pose_in_identity_frame(&self.identity, frame, opts)?;
        let targets = matched
            .matches
            .targets(&placed)
            .ok_or(LearnedError::FrameSize {
                frame: 0,
                got: frame.len(),
                expected: matched.matches.pose_vertices,
            })?;
        let canonical = matched.confidence.clone();
        let mut m = matched;
        for _ in 0..rounds {
            let out = self.rotation.transfer(&targets, Some(&m.confidence))?;
            let residual: Vec<f32> = out
                .iter()
                .zip(&targets)
                .map(|(a, b)| a.distance(*b))
                .collect();
            let mut sorted = residual.clone();
            sorted.sort_unstable_by(f32::total_cmp);
            let Some(&median) = sorted.get(sorted.len() / 2) else {
                break;
            };
            let s = (scale * median).max(1e-6);
            m.confidence = canonical
                .iter()
                .zip(&residual)
                .map(|(c, r)| c / (1.0 + (r / s) * (r / s)))
                .collect();
        }
        Ok(m)
    }

    /// Every frame of the matched pose source transferred onto the identity (in the identity's
    /// frame and vertex order), frames in parallel. With `fallback` (one mesh per frame in the
    /// identity's frame and order, e.g. the network's result), doubtful vertices are placed by it.
    pub fn transfer_many(
        &self,
        matched: &PoseMatch,
        frames: &[&[Vec3]],
        opts: &TransferOptions,
        fallback: Option<&[&[Vec3]]>,
    ) -> Result<Vec<Vec<Vec3>>, LearnedError> {
        if let Some(f) = fallback.filter(|f| f.len() != frames.len()) {
            return Err(LearnedError::FallbackCount {
                got: f.len(),
                expected: frames.len(),
            });
        }
        let one = |k: usize| -> Result<Vec<Vec3>, LearnedError> {
            let frame = frames[k];
            let placed = pose_in_identity_frame(&self.identity, frame, opts)?;
            let targets = matched
                .matches
                .targets(&placed)
                .ok_or(LearnedError::FrameSize {
                    frame: k,
                    got: frame.len(),
                    expected: matched.matches.pose_vertices,
                })?;
            Ok(match fallback {
                Some(f) => {
                    self.rotation
                        .transfer_with_fallback(&targets, &matched.confidence, f[k])?
                }
                None => self
                    .rotation
                    .transfer(&targets, Some(&matched.confidence))?,
            })
        };
        if frames.is_empty() {
            return Ok(Vec::new());
        }
        // The first frame alone factors the confidence-weighted system (cached for the rest).
        let first = one(0)?;
        let rest: Result<Vec<_>, _> = (1..frames.len()).into_par_iter().map(one).collect();
        Ok(std::iter::once(first).chain(rest?).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in network whose canonical coordinate is the placed point itself: exact for a
    /// pose mesh that is the identity in another vertex order.
    struct Itself;

    impl CorrBackend for Itself {
        fn describe(&self) -> String {
            "test: canonical = input".into()
        }
        fn canonical(&mut self, meshes: &[&[Vec3]]) -> Result<Vec<Vec<Vec3>>, BackendError> {
            npt_core::corr::check_meshes(meshes)?;
            Ok(meshes.iter().map(|m| m.to_vec()).collect())
        }
    }

    struct Grid {
        positions: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
    }

    fn grid() -> Grid {
        let n = 9;
        let mut positions = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (x, z) = (i as f32 * 0.05, j as f32 * 0.2);
                positions.push(Vec3::new(x, 0.02 * (x * 9.0).sin(), z));
            }
        }
        let mut triangles = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let v = (j * n + i) as u32;
                let n = n as u32;
                triangles.push([v, v + 1, v + n + 1]);
                triangles.push([v, v + n + 1, v + n]);
            }
        }
        Grid {
            positions,
            triangles,
        }
    }

    #[test]
    fn a_reordered_copy_of_the_identity_gives_the_identity_back() {
        let id = grid();
        let opts = TransferOptions::default();
        let lt = LearnedTransfer::new(
            &mut Itself,
            &id.positions,
            &id.triangles,
            &opts,
            RotationOptions::default(),
        )
        .unwrap();
        // The pose: the identity reversed and moved (placement centres it again).
        let pose: Vec<Vec3> = id.positions.iter().rev().map(|p| *p + Vec3::X).collect();
        let m = lt.match_pose(&mut Itself, &pose, &opts).unwrap();
        assert_eq!(m.sure_share(), 1.0);
        let out = lt.transfer_many(&m, &[&pose, &pose], &opts, None).unwrap();
        assert_eq!(out.len(), 2);
        for r in &out {
            for (a, b) in r.iter().zip(&id.positions) {
                assert!(a.distance(*b) < 1e-3, "{a} vs {b}");
            }
        }
        assert!(matches!(
            lt.transfer_many(&m, &[&pose[1..]], &opts, None),
            Err(LearnedError::FrameSize { frame: 0, .. })
        ));
        assert!(matches!(
            lt.transfer_many(&m, &[&pose], &opts, Some(&[])),
            Err(LearnedError::FallbackCount { .. })
        ));
    }

    #[test]
    fn doubtful_vertices_follow_the_fallback() {
        let id = grid();
        let opts = TransferOptions::default();
        let mut lt = LearnedTransfer::new(
            &mut Itself,
            &id.positions,
            &id.triangles,
            &opts,
            RotationOptions::default(),
        )
        .unwrap();
        // Every match doubtful: the pose is the identity scaled, so no canonical point coincides.
        lt.sure = 1e-6;
        let pose: Vec<Vec3> = id.positions.iter().map(|p| *p * 1.5).collect();
        let m = lt.match_pose(&mut Itself, &pose, &opts).unwrap();
        assert!(m.confidence.iter().filter(|&&c| c == 0.0).count() > id.positions.len() / 2);
        let fallback: Vec<Vec3> = id.positions.iter().map(|p| *p + Vec3::Y).collect();
        let out = lt
            .transfer_many(&m, &[&pose], &opts, Some(&[&fallback]))
            .unwrap();
        let off: f32 = out[0]
            .iter()
            .zip(&fallback)
            .map(|(a, b)| a.distance(*b))
            .sum::<f32>()
            / fallback.len() as f32;
        assert!(off < 0.05, "mean distance to the fallback {off}");
    }
}
