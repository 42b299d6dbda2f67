//! Which way a body faces in its file, and finding out when the file does not say.
//!
//! The network only ever saw bodies facing its front (-Y, Z up: Anny's frame), turned by at most
//! 15 degrees; a body that faces sideways comes out torn. Files from other tools face any of the four
//! horizontal directions, so each mesh is turned by quarter turns about the up axis into the
//! network's front before the network runs, and the result is turned back.

use crate::backend::{Backend, BackendError};
use crate::metrics::edge_distortion;
use crate::transfer::{finite_in_network, Placement, TransferOptions};
use glam::Vec3;

/// The direction a body faces, named in glTF's axes (Y up, +Z is glTF's front). A Z-up file uses the
/// names of its axes once mapped to Y up (the same map the up axis applies), so Anny's and the kit's
/// front (-Y with Z up) is `PlusZ` too: the default everywhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Facing {
    #[default]
    PlusZ,
    MinusZ,
    PlusX,
    MinusX,
}

impl Facing {
    pub const ALL: [Facing; 4] = [Facing::PlusZ, Facing::PlusX, Facing::MinusZ, Facing::MinusX];

    /// Counter-clockwise quarter turns about the network's up axis (seen from above) that bring a
    /// body facing this way to the network's front.
    pub fn turns(self) -> u8 {
        match self {
            Facing::PlusZ => 0,
            Facing::MinusX => 1,
            Facing::MinusZ => 2,
            Facing::PlusX => 3,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Facing::PlusZ => "+z",
            Facing::MinusZ => "-z",
            Facing::PlusX => "+x",
            Facing::MinusX => "-x",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == s)
    }
}

impl std::fmt::Display for Facing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `p` turned by `turns` counter-clockwise quarter turns about Z. Exact in floating point (only
/// swaps and sign changes), so a turned mesh turned back is bit-identical.
pub fn quarter_turns(p: Vec3, turns: u8) -> Vec3 {
    match turns % 4 {
        0 => p,
        1 => Vec3::new(-p.y, p.x, p.z),
        2 => Vec3::new(-p.x, -p.y, p.z),
        _ => Vec3::new(p.y, -p.x, p.z),
    }
}

/// Whether a side's facing is known or to be found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FacingChoice {
    /// Find it: see [`detect_facing`].
    #[default]
    Auto,
    Fixed(Facing),
}

impl FacingChoice {
    /// The facing when it is given.
    pub fn known(self) -> Option<Facing> {
        match self {
            FacingChoice::Fixed(f) => Some(f),
            FacingChoice::Auto => None,
        }
    }

    /// The facing when given, else the files' convention (`+z`): what a side keeps unless
    /// detection finds a clearly better turn.
    pub fn or_convention(self) -> Facing {
        self.known().unwrap_or_default()
    }
}

/// What [`detect_facing`] chose, with the figures it chose by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FacingFound {
    pub identity: Facing,
    pub pose: Facing,
    /// Edge-length distortion of the chosen candidate's result against the identity (sample).
    pub edge_distortion: f64,
    /// Its mean surface distance to the pose mesh over the pose's height (sample).
    pub pose_distance: f64,
}

/// How much better a turned candidate must score than the files' own convention to be chosen: a
/// body that faces the convention keeps it unless the network clearly says otherwise. Measured on a kit
/// pair, the right pose facing scores 0.54-0.66x the wrong ones on pose distance; the right
/// identity facing 0.73x (tiny model) and 0.81x (1.56 M model, mid-training) its 180-degree turn on
/// mean edge distortion, and about 0.6x the sideways turns.
pub const FACING_MARGIN: f64 = 0.9;

/// Triangles of the identity sample the candidates are scored on (about 1,500 vertices), and pose
/// vertices they see. The network was trained on 1,024-vertex subsets (its statistics and max-pool
/// are estimated from them), so a sample of this size ranks candidates as the whole mesh would, at a
/// fraction of the cost: 16 candidates cost about as much as 2 full transfers of a kit body.
pub const SAMPLE_TRIANGLES: usize = 512;
pub const SAMPLE_POSE_VERTICES: usize = 2048;

/// Finds the facings (of the sides set to `Auto`) whose transfer is most plausible. Every candidate
/// pair of quarter turns runs through the network on a sample of the meshes (every pose candidate in
/// one batch per identity candidate: 4 calls at most) and is scored by two figures that need no
/// ground truth, each deciding the side it sees: a wrongly turned pose gives a body that is not in
/// the pose's pose, so the pose's facing is the one whose result lies closest to the pose mesh's
/// surface; a wrongly turned identity gives a torn body, so the identity's facing is the one whose
/// results (mean over the pose candidates) keep the identity's edge lengths best. (A wrong pose facing
/// changes the edge figure little, and a wrong identity facing the surface figure little.) Either
/// side keeps the files' convention unless a turn beats it by [`FACING_MARGIN`]. Meshes are placed
/// (centred, scaled) from their full point sets, as the real transfer does; `pose` is one frame (for
/// an animation, its first).
pub fn detect_facing(
    backend: &mut dyn Backend,
    identity: &[Vec3],
    triangles: &[[u32; 3]],
    pose: &[Vec3],
    opts: &TransferOptions,
    identity_choice: FacingChoice,
    pose_choice: FacingChoice,
) -> Result<FacingFound, BackendError> {
    let candidates = |c: FacingChoice| c.known().map_or(Facing::ALL.to_vec(), |f| vec![f]);
    let (id_points, id_triangles) = face_sample(identity, triangles, SAMPLE_TRIANGLES);
    if id_triangles.is_empty() {
        return Err(BackendError::Input(
            "the identity mesh has no usable triangles".into(),
        ));
    }
    let step = pose.len().div_ceil(SAMPLE_POSE_VERTICES).max(1);
    let pose_points: Vec<Vec3> = pose.iter().step_by(step).copied().collect();
    let id_place = Placement::new(identity, opts.identity_up, opts.scale);
    let pose_place = Placement::new(pose, opts.pose_up, opts.scale);
    let pose_facings = candidates(pose_choice);
    // The pose's candidates do not depend on the identity's: placed once, run with each identity.
    let pose_nets: Vec<Vec<Vec3>> = pose_facings
        .iter()
        .map(|&pf| finite_in_network(pose_place.facing(pf).to_network(&pose_points), "pose"))
        .collect::<Result<_, _>>()?;
    let refs: Vec<&[Vec3]> = pose_nets.iter().map(Vec::as_slice).collect();
    let pose_default = pose_choice.or_convention();
    // Per identity candidate: its best pose candidate (by distance to the pose mesh), and its own
    // score, the mean edge distortion over every pose candidate (steadier than one result's).
    let mut per_identity: Vec<(FacingFound, f64)> = Vec::with_capacity(4);
    for idf in candidates(identity_choice) {
        let id_net = finite_in_network(id_place.facing(idf).to_network(&id_points), "identity")?;
        let outs = backend.forward(&id_net, &refs)?;
        let scored: Vec<FacingFound> = pose_facings
            .iter()
            .zip(&outs)
            .zip(&pose_nets)
            .map(|((&pf, out), pose_net)| FacingFound {
                identity: idf,
                pose: pf,
                // Edge ratios do not change with the placement's scale: the network frame will do.
                edge_distortion: finite_or_inf(edge_distortion(&id_triangles, out, &id_net)),
                pose_distance: finite_or_inf(Some(relative_surface_distance(out, pose_net))),
            })
            .collect();
        let identity_score =
            scored.iter().map(|f| f.edge_distortion).sum::<f64>() / scored.len().max(1) as f64;
        if let Some(best) = choose(&scored, |f| f.pose == pose_default, |f| f.pose_distance) {
            per_identity.push((*best, identity_score));
        }
    }
    let identity_default = identity_choice.or_convention();
    choose(&per_identity, |f| f.0.identity == identity_default, |f| f.1)
        .map(|f| f.0)
        .ok_or_else(|| BackendError::Input("no facing candidate could be scored".into()))
}

/// The item with the lowest `score`, unless the default one is within [`FACING_MARGIN`] of it.
fn choose<T>(
    items: &[T],
    is_default: impl Fn(&T) -> bool,
    score: impl Fn(&T) -> f64,
) -> Option<&T> {
    let best = items.iter().min_by(|a, b| score(a).total_cmp(&score(b)))?;
    // Scores are finite or +inf (never NaN), so "not clearly better" is a plain comparison.
    match items.iter().find(|f| is_default(f)) {
        Some(d) if score(best) >= score(d) * FACING_MARGIN => Some(d),
        _ => Some(best),
    }
}

fn finite_or_inf(x: Option<f64>) -> f64 {
    x.filter(|v| v.is_finite()).unwrap_or(f64::INFINITY)
}

/// Symmetric mean nearest-point distance between the result and the pose mesh, over the pose's
/// height: how far the result is from standing in the pose's pose (bodies differ, so never 0).
fn relative_surface_distance(result: &[Vec3], pose: &[Vec3]) -> f64 {
    let (lo, hi) = crate::normalize::bounds(pose);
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

    #[test]
    fn quarter_turns_bring_each_facing_to_the_network_front() {
        // The network's front is -Y; a body facing `f` has its front along these network axes
        // (glTF names, mapped from Y up: +Z -> -Y, +X -> +X).
        let front_of = |f: Facing| match f {
            Facing::PlusZ => Vec3::NEG_Y,
            Facing::MinusZ => Vec3::Y,
            Facing::PlusX => Vec3::X,
            Facing::MinusX => Vec3::NEG_X,
        };
        for f in Facing::ALL {
            assert_eq!(quarter_turns(front_of(f), f.turns()), Vec3::NEG_Y, "{f}");
            let p = Vec3::new(0.3, -1.7, 0.9);
            assert_eq!(quarter_turns(quarter_turns(p, f.turns()), 4 - f.turns()), p);
            assert_eq!(Facing::parse(f.name()), Some(f));
        }
        assert_eq!(Facing::parse("+y"), None);
    }
}
