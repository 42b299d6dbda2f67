//! Which way a body faces in its file, and finding out when the file does not say.
//!
//! The network only ever saw bodies facing its front (-Y, Z up: Anny's frame), turned by at most
//! 15 degrees; a body that faces sideways comes out torn. Files from other tools face any of the four
//! horizontal directions, so each mesh is turned by quarter turns about the up axis into the
//! network's front before the network runs, and the result is turned back. Here: the search by the
//! network's plausibility, for what the geometry (`npt_geom::facing`) leaves open.

use crate::backend::{Backend, BackendError};
use crate::transfer::{finite_in_network, Placement, TransferOptions};
use glam::Vec3;
use npt_geom::facing::{Facing, FacingChoice};
use npt_geom::metrics::edge_distortion;

/// What [`detect_facing`] chose, with the figures it chose by (one scored candidate pair).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FacingFound {
    pub identity: Facing,
    pub pose: Facing,
    /// Edge-length distortion of the candidate's result against the identity (sample); `None` when
    /// no transfer was scored (the identity's facing given: see [`score_facings`]).
    pub edge_distortion: Option<f64>,
    /// The result's mean surface distance to the pose mesh over the pose's height (sample); `None`
    /// as above.
    pub pose_distance: Option<f64>,
    /// Self-transfer error of the identity turned this way (see [`self_transfer_error`]).
    pub identity_self: f64,
    /// Self-transfer error of the pose mesh turned this way.
    pub pose_self: f64,
    /// Set by [`choose_facing`]: a turn of the identity that scored better than the one kept, by
    /// less than [`FACING_TURN_MARGIN`] (the facing is then doubtful).
    pub identity_rival: Option<Facing>,
    /// The same for the pose.
    pub pose_rival: Option<Facing>,
}

impl FacingFound {
    /// What the identity's facing is chosen by (lower is better), for one pose candidate.
    pub fn identity_score(&self) -> f64 {
        product(self.edge_distortion.unwrap_or(1.0), self.identity_self)
    }

    /// What the pose's facing is chosen by (lower is better): the product of its two figures, or
    /// its self-transfer error alone where no transfer was scored.
    pub fn pose_score(&self) -> f64 {
        product(self.pose_distance.unwrap_or(1.0), self.pose_self)
    }
}

/// `a * b` for figures in [0, +inf]; 0 x inf counts as unusable (+inf), never NaN.
fn product(a: f64, b: f64) -> f64 {
    let p = a * b;
    if p.is_nan() {
        f64::INFINITY
    } else {
        p
    }
}

/// How much better a turned candidate must score than the files' own convention to be chosen
/// ([`FACING_TURN_MARGIN`]) or to make the convention doubtful (this margin): a body that faces the
/// convention keeps it unless the network clearly says otherwise. The scores
/// are products of two figures; on 30 kit meshes per benchmark set turned every quarter way
/// (`crates/npt-runtime/examples/facing_scores.rs` prints them for any pair), the right facing's
/// self-transfer error alone is a median 0.15-0.25x the best wrong one's on seen and unseen poses
/// and 0.5-0.7x on the wide set's extreme ones; the surface distance alone separates far less
/// (median 0.57-0.71x, 0.8x on the wide set).
pub const FACING_MARGIN: f64 = 0.9;

/// How much better a turned candidate must score than the convention to be taken. Between this and
/// [`FACING_MARGIN`] the convention is kept and reported doubtful, naming the turn. Measured on the
/// kit, identity as the kit has it (`cargo run --release -p npt-cli --example facing_margins`,
/// 2026-12-24, AMD EPYC): with every pose facing +z (216 pairs) the best wrong turn scored down to
/// 0.59 of the right one (5 pairs below 0.9, all wide); with the pose truly turned (36 pairs per
/// set, three turns each) the right turn scored at most 0.40 / 0.21 of the convention on seen /
/// unseen poses (median 0.03 / 0.04) and a median 0.31 on wide ones (p90 0.57; a few wide poses
/// score worse turned right than not: no margin finds those). The figures move with the vertex
/// order of the sampled points: `npt eval`, which shuffles, turned pair 209 at 0.5 and none at 0.4
/// (5 doubtful). So a wide pose truly turned may keep the convention, with a warning naming the
/// turn; never a silent turn on the benchmark.
pub const FACING_TURN_MARGIN: f64 = 0.4;

/// Triangles of the identity sample the candidates are scored on (about 770 vertices), and pose
/// vertices they see. The network was trained on 1,024-vertex subsets (its statistics and max-pool
/// are estimated from them), and ranks candidates on a few hundred points as on thousands:
/// `python -m npt_train.facing_check assets/weights/npt-mid-maxpool.safetensors --meshes 20
/// --pose-vertices P --identity-vertices I` found the right turn of 20 / 20 / 19 seen / unseen /
/// wide-unseen kit poses by the product with (P, I) = (2048, 1500), (1024, 750) and (512, 512)
/// alike (2026-12-17).
pub const SAMPLE_TRIANGLES: usize = 256;
pub const SAMPLE_POSE_VERTICES: usize = 512;
/// Pose vertices when only the pose's facing is searched (the identity's is given or read from its
/// shape). Then the pose candidates are scored by their self-transfer alone (no transfer onto the
/// identity, the search's costliest call before): on 40 kit poses per set turned all
/// four ways (`python -m npt_train.facing_check assets/weights/npt-mid-maxpool.safetensors
/// --meshes 40 --pose-vertices P --identity-vertices 256`, 2026-12-17), the right turn by
/// self-transfer alone 40 / 40 / 35, 40 / 40 / 36 and 40 / 40 / 37 (seen / unseen / wide-unseen) for
/// P = 512, 384 and 256, by the product 40 / 40 / 36, 36 and 35.
pub const SAMPLE_POSE_VERTICES_GIVEN_IDENTITY: usize = 256;

/// Finds the facings (of the sides set to `Auto`) whose transfer is most plausible, by figures that
/// need no ground truth. The network only knows bodies that face its front, so a mesh turned the
/// wrong way is out of its range, and two things show it:
/// - **Self-transfer.** A mesh given as both pose and identity should come back unchanged; turned
///   wrongly, it comes back changed (a torn or differently posed body). This is each side's
///   strongest evidence.
/// - **The transfer itself.** A wrongly turned pose gives a body that is not in the pose's pose (its
///   result lies further from the pose mesh's surface); a wrongly turned identity gives a torn body
///   (its results keep the identity's edge lengths worse, averaged over the pose candidates).
///
/// Each side is chosen by the product of its two figures, and keeps the files' convention unless a
/// turn beats it by [`FACING_TURN_MARGIN`]. Meshes are placed (centred, scaled) from their full point
/// sets, as the real transfer does; `pose` is one frame (for an animation, its first).
pub fn detect_facing(
    backend: &mut dyn Backend,
    identity: &[Vec3],
    triangles: &[[u32; 3]],
    pose: &[Vec3],
    opts: &TransferOptions,
    identity_choice: FacingChoice,
    pose_choice: FacingChoice,
) -> Result<FacingFound, BackendError> {
    let scored = score_facings(
        backend,
        identity,
        triangles,
        pose,
        opts,
        identity_choice,
        pose_choice,
    )?;
    choose_facing(&scored, identity_choice, pose_choice)
        .ok_or_else(|| BackendError::Input("no facing candidate could be scored".into()))
}

/// Every candidate pair of facings (of the sides set to `Auto`) with its figures, in
/// identity-major order: what [`detect_facing`] chooses from, for tools that show the evidence.
/// Network calls: one per candidate of each side for the self-transfers, and one per identity
/// candidate for the transfers (all pose candidates in its batch). With the identity's facing
/// given, only the pose candidates' self-transfers run, on
/// [`SAMPLE_POSE_VERTICES_GIVEN_IDENTITY`] vertices (the transfer figures are then `None`).
pub fn score_facings(
    backend: &mut dyn Backend,
    identity: &[Vec3],
    triangles: &[[u32; 3]],
    pose: &[Vec3],
    opts: &TransferOptions,
    identity_choice: FacingChoice,
    pose_choice: FacingChoice,
) -> Result<Vec<FacingFound>, BackendError> {
    let candidates = |c: FacingChoice| c.known().map_or(Facing::ALL.to_vec(), |f| vec![f]);
    let given_identity = identity_choice.known();
    let pose_budget = if given_identity.is_some() {
        SAMPLE_POSE_VERTICES_GIVEN_IDENTITY
    } else {
        SAMPLE_POSE_VERTICES
    };
    let (id_points, id_triangles) = face_sample(identity, triangles, SAMPLE_TRIANGLES);
    if id_triangles.is_empty() {
        return Err(BackendError::Input(
            "the identity mesh has no usable triangles".into(),
        ));
    }
    let step = pose.len().div_ceil(pose_budget).max(1);
    let pose_points: Vec<Vec3> = pose.iter().step_by(step).copied().collect();
    let pose_place = Placement::new(pose, opts.pose_up, opts.scale);
    let pose_facings = candidates(pose_choice);
    // The pose's candidates do not depend on the identity's: placed and self-transferred once.
    let pose_nets: Vec<Vec<Vec3>> = pose_facings
        .iter()
        .map(|&pf| finite_in_network(pose_place.facing(pf).to_network(&pose_points), "pose"))
        .collect::<Result<_, _>>()?;
    let pose_selfs: Vec<f64> = pose_nets
        .iter()
        .map(|p| self_transfer_error(backend, p))
        .collect::<Result<_, _>>()?;
    if let Some(identity) = given_identity {
        let scored = pose_facings
            .iter()
            .zip(&pose_selfs)
            .map(|(&pose, &pose_self)| FacingFound {
                identity,
                pose,
                edge_distortion: None,
                pose_distance: None,
                identity_self: 0.0,
                pose_self,
                identity_rival: None,
                pose_rival: None,
            });
        return Ok(scored.collect());
    }
    let id_place = Placement::new(identity, opts.identity_up, opts.scale);
    let refs: Vec<&[Vec3]> = pose_nets.iter().map(Vec::as_slice).collect();
    let mut scored = Vec::with_capacity(16);
    for idf in candidates(identity_choice) {
        let id_net = finite_in_network(id_place.facing(idf).to_network(&id_points), "identity")?;
        let identity_self = self_transfer_error(backend, &id_net)?;
        let outs = backend.forward(&id_net, &refs)?;
        for (((&pf, out), pose_net), &pose_self) in pose_facings
            .iter()
            .zip(&outs)
            .zip(&pose_nets)
            .zip(&pose_selfs)
        {
            scored.push(FacingFound {
                identity: idf,
                pose: pf,
                // Edge ratios do not change with the placement's scale: the network frame will do.
                edge_distortion: Some(finite_or_inf(edge_distortion(&id_triangles, out, &id_net))),
                pose_distance: Some(finite_or_inf(Some(relative_surface_distance(
                    out, pose_net,
                )))),
                identity_self,
                pose_self,
                identity_rival: None,
                pose_rival: None,
            });
        }
    }
    Ok(scored)
}

/// How much the network changes a mesh given as both its pose and its identity: the mean squared
/// difference (bounding-box centres aligned, as PMD does) over the squared height. 0 for a perfect
/// network on any body it knows; `+inf` when the result is not finite.
pub fn self_transfer_error(
    backend: &mut dyn Backend,
    points: &[Vec3],
) -> Result<f64, BackendError> {
    let out = backend.forward(points, &[points])?;
    let Some(out) = out.first() else {
        return Ok(f64::INFINITY);
    };
    let (lo, hi) = npt_mesh::bounds::bounds(points);
    let (olo, ohi) = npt_mesh::bounds::bounds(out);
    let shift = (olo + ohi) * 0.5 - (lo + hi) * 0.5;
    let height = f64::from((hi - lo).z).max(1e-6);
    let sum: f64 = out
        .iter()
        .zip(points)
        .map(|(o, p)| f64::from((*o - shift).distance_squared(*p)))
        .sum();
    Ok(finite_or_inf(Some(
        sum / points.len().max(1) as f64 / (height * height),
    )))
}

/// The choice among scored candidates ([`score_facings`]'s): per identity candidate, its best pose candidate by
/// [`FacingFound::pose_score`], and its own score, [`FacingFound::identity_score`] averaged over
/// every pose candidate (steadier than one result's); then the best identity candidate. A side
/// whose convention is kept although a turn scored better (by less than [`FACING_TURN_MARGIN`])
/// names that turn as its rival.
pub fn choose_facing(
    scored: &[FacingFound],
    identity_choice: FacingChoice,
    pose_choice: FacingChoice,
) -> Option<FacingFound> {
    let pose_default = pose_choice.or_convention();
    let mut per_identity: Vec<(FacingFound, f64)> = Vec::with_capacity(4);
    for idf in Facing::ALL {
        let of_idf: Vec<FacingFound> = scored
            .iter()
            .copied()
            .filter(|f| f.identity == idf)
            .collect();
        if of_idf.is_empty() {
            continue;
        }
        let identity_score =
            of_idf.iter().map(FacingFound::identity_score).sum::<f64>() / of_idf.len() as f64;
        let picked = choose(&of_idf, |f| f.pose == pose_default, FacingFound::pose_score);
        if let Some((best, rival)) = picked {
            let mut best = *best;
            best.pose_rival = rival.map(|r| r.pose);
            per_identity.push((best, identity_score));
        }
    }
    let identity_default = identity_choice.or_convention();
    let (best, rival) = choose(&per_identity, |f| f.0.identity == identity_default, |f| f.1)?;
    let mut found = best.0;
    found.identity_rival = rival.map(|r| r.0.identity);
    Some(found)
}

/// The item with the lowest `score`, unless the default one is within [`FACING_TURN_MARGIN`] of
/// it; beside it, the better-scoring item kept from being chosen when it beat the default by more
/// than [`FACING_MARGIN`] (a doubtful default).
fn choose<T>(
    items: &[T],
    is_default: impl Fn(&T) -> bool,
    score: impl Fn(&T) -> f64,
) -> Option<(&T, Option<&T>)> {
    let best = items.iter().min_by(|a, b| score(a).total_cmp(&score(b)))?;
    // Scores are finite or +inf (never NaN), so "not clearly better" is a plain comparison.
    match items.iter().find(|f| is_default(f)) {
        Some(d) if score(best) >= score(d) * FACING_TURN_MARGIN => {
            let doubtful = score(best) < score(d) * FACING_MARGIN;
            Some((d, doubtful.then_some(best)))
        }
        _ => Some((best, None)),
    }
}

fn finite_or_inf(x: Option<f64>) -> f64 {
    x.filter(|v| v.is_finite()).unwrap_or(f64::INFINITY)
}

/// Symmetric mean nearest-point distance between the result and the pose mesh, over the pose's
/// height: how far the result is from standing in the pose's pose (bodies differ, so never 0).
fn relative_surface_distance(result: &[Vec3], pose: &[Vec3]) -> f64 {
    let (lo, hi) = npt_mesh::bounds::bounds(pose);
    let height = f64::from((hi - lo).z).max(1e-6);
    chamfer(result, pose) / height
}

/// Symmetric mean nearest-point distance between two point sets (brute force: both are samples of
/// a few thousand points).
fn chamfer(a: &[Vec3], b: &[Vec3]) -> f64 {
    let one_way = |from: &[Vec3], to: &[Vec3]| -> f64 {
        let sum: f64 = from
            .iter()
            .map(|p| {
                let d2 = to
                    .iter()
                    .map(|q| p.distance_squared(*q))
                    .fold(f32::INFINITY, f32::min);
                f64::from(d2.sqrt())
            })
            .sum();
        sum / from.len().max(1) as f64
    };
    0.5 * (one_way(a, b) + one_way(b, a))
}

/// Every k-th triangle (at most `max` of them, spread over the whole list) with the vertices they
/// use, re-indexed: whole triangles, so edge lengths can be scored on the sample.
fn face_sample(points: &[Vec3], triangles: &[[u32; 3]], max: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let n = points.len() as u32;
    let valid: Vec<[u32; 3]> = triangles
        .iter()
        .copied()
        .filter(|t| t.iter().all(|&i| i < n))
        .collect();
    let step = valid.len().div_ceil(max.max(1)).max(1);
    let mut index = vec![u32::MAX; points.len()];
    let mut sample = Vec::new();
    let mut tris = Vec::new();
    for t in valid.iter().step_by(step) {
        tris.push(t.map(|i| {
            let slot = &mut index[i as usize];
            if *slot == u32::MAX {
                *slot = sample.len() as u32;
                sample.push(points[i as usize]);
            }
            *slot
        }));
    }
    (sample, tris)
}

#[cfg(test)]
mod tests {
    use super::*;
    use npt_geom::facing::quarter_turns;

    /// A tube standing on Z with a nose on its front (-Y) and 3 extra ridges so no turn looks alike.
    fn body(width: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        const RINGS: u32 = 24;
        const AROUND: u32 = 16;
        let mut points = Vec::new();
        for k in 0..RINGS {
            for j in 0..AROUND {
                // j = 0 looks along -Y.
                let t =
                    -std::f32::consts::FRAC_PI_2 + j as f32 * std::f32::consts::TAU / AROUND as f32;
                let r = match j {
                    0 if k == RINGS - 3 => 0.45, // the nose
                    0 => 0.2,
                    4 | 8 | 12 => 0.15 + 0.0025 * j as f32,
                    _ => 0.14,
                };
                points.push(Vec3::new(
                    width * r * t.cos(),
                    r * t.sin(),
                    1.7 * k as f32 / (RINGS - 1) as f32,
                ));
            }
        }
        (points, crate::testing::tube_triangles(RINGS, AROUND))
    }

    /// Where a test body's nose points from the vertical through its centroid.
    fn nose(points: &[Vec3]) -> Vec3 {
        let c = points.iter().copied().sum::<Vec3>() / points.len().max(1) as f32;
        let horizontal = |p: &Vec3| (*p - c).truncate().length();
        points
            .iter()
            .max_by(|a, b| horizontal(a).total_cmp(&horizontal(b)))
            .map_or(Vec3::ZERO, |p| *p - c)
    }

    /// Stands in for a network that only knows front-facing identities and follows any pose: an
    /// identity whose nose looks along -Y comes back turned the way the pose's nose looks, any other
    /// is torn (stretched along X). Every pose candidate then gives a result as close to its pose,
    /// so only the pose's self-transfer (a torn body when the pose, as identity, is turned wrongly)
    /// tells the pose's facing.
    struct FrontOnly;

    impl Backend for FrontOnly {
        fn describe(&self) -> String {
            "front-only".into()
        }

        fn forward(
            &mut self,
            identity: &[Vec3],
            poses: &[&[Vec3]],
        ) -> Result<Vec<Vec<Vec3>>, BackendError> {
            let n = nose(identity);
            let knows = n.y < -n.x.abs();
            Ok(poses
                .iter()
                .map(|pose| {
                    let to = nose(pose);
                    let turns = (0..4u8)
                        .max_by(|&a, &b| {
                            let along = |k| quarter_turns(Vec3::NEG_Y, k).dot(to);
                            along(a).total_cmp(&along(b))
                        })
                        .unwrap_or(0);
                    identity
                        .iter()
                        .map(|&p| {
                            let p = if knows {
                                p
                            } else {
                                Vec3::new(p.x * 1.5, p.y, p.z)
                            };
                            quarter_turns(p, turns)
                        })
                        .collect()
                })
                .collect())
        }
    }

    #[test]
    fn each_side_gets_the_facing_whose_self_transfer_comes_back_unchanged() {
        let (identity, triangles) = body(1.0);
        let (pose, _) = body(1.3);
        let opts = TransferOptions::default();
        for (idf, pf) in [
            (Facing::PlusZ, Facing::PlusZ),
            (Facing::PlusX, Facing::MinusX),
            (Facing::MinusZ, Facing::PlusX),
            (Facing::MinusX, Facing::MinusZ),
        ] {
            // A body facing `f` in its file, made from the front-facing one.
            let facing = |points: &[Vec3], f: Facing| -> Vec<Vec3> {
                points
                    .iter()
                    .map(|&p| quarter_turns(p, 4 - f.turns()))
                    .collect()
            };
            let found = detect_facing(
                &mut FrontOnly,
                &facing(&identity, idf),
                &triangles,
                &facing(&pose, pf),
                &opts,
                FacingChoice::Auto,
                FacingChoice::Auto,
            )
            .unwrap();
            assert_eq!((found.identity, found.pose), (idf, pf));
            assert_eq!(found.identity_self, 0.0);
            assert_eq!(found.pose_self, 0.0);
        }
    }
}
