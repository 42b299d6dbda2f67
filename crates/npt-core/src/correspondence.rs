//! Where each identity vertex sits on the pose mesh: by vertex order when both meshes are bodies of
//! one template, or by nearest neighbours in a learned canonical body space otherwise.
//!
//! A correspondence turns pose transfer into a geometric problem: rotation transfer
//! (`npt_deform::rotation`) turns the identity's own surface patch by patch to follow the pose
//! mesh's, which keeps the identity's shape by construction. With the true correspondence it scored
//! PMD x1e-4 6.0 on five kit pairs where the network with refinement scored 22.3 (numpy prototype,
//! `docs/ROTATION_TRANSFER.md`); a correspondence off by 5 cm RMS loses that (16-29), so the matcher
//! reports a confidence per vertex and the solver treats doubtful vertices apart.

use crate::backend::BackendError;
use crate::facing::Facing;
use crate::transfer::{finite_in_network, Placement, TransferOptions};
use glam::Vec3;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use std::num::NonZero;

/// How a transfer finds where the identity's vertices are on the pose mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Correspondence {
    /// By vertex order when the meshes share a topology, else the default path for meshes that
    /// share nothing.
    #[default]
    Auto,
    /// By vertex order; an error unless the meshes share a topology.
    Index,
    /// None: the network alone (with refinement onto the identity's surface).
    None,
    /// The correspondence network's canonical coordinates, matched by nearest neighbours.
    Learned,
}

impl Correspondence {
    pub const ALL: [Correspondence; 4] = [Self::Auto, Self::Index, Self::None, Self::Learned];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Index => "index",
            Self::None => "none",
            Self::Learned => "learned",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.as_str() == s)
    }
}

impl std::fmt::Display for Correspondence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why two meshes do not share a topology, or `None` when they do: the same vertex count and the
/// same triangle list, corner for corner (two bodies of one template, such as two kit bodies or two
/// characters of a game's base mesh). Vertex order is then a correspondence.
pub fn topology_mismatch(
    identity_vertices: usize,
    identity_triangles: &[[u32; 3]],
    pose_vertices: usize,
    pose_triangles: &[[u32; 3]],
) -> Option<String> {
    if identity_vertices != pose_vertices {
        return Some(format!(
            "the identity has {identity_vertices} vertices and the pose mesh {pose_vertices}"
        ));
    }
    if identity_triangles.len() != pose_triangles.len() {
        return Some(format!(
            "both have {identity_vertices} vertices, but the identity has {} triangles and the pose \
             mesh {}",
            identity_triangles.len(),
            pose_triangles.len()
        ));
    }
    identity_triangles
        .iter()
        .zip(pose_triangles)
        .position(|(a, b)| a != b)
        .map(|k| {
            format!(
                "both have {identity_vertices} vertices and {} triangles, but triangle {k} differs",
                identity_triangles.len()
            )
        })
}

/// The pose mesh's points in the identity's frame: placed into the network's frame as the pose
/// (its up axis, scale and facing), then back out as the identity. What a correspondence-based
/// transfer aims the identity's vertices at; the result then lands where the network's would.
/// Meshes that overflow when placed (coordinates near the floating-point limit) are an input
/// error, as on the network's route.
pub fn pose_in_identity_frame(
    identity: &[Vec3],
    pose: &[Vec3],
    opts: &TransferOptions,
) -> Result<Vec<Vec3>, BackendError> {
    measurable(identity, "identity")?;
    measurable(pose, "pose")?;
    let id_place =
        Placement::new(identity, opts.identity_up, opts.scale).facing(opts.identity_facing);
    finite_in_network(id_place.to_network(identity), "identity")?;
    let pose_place = Placement::new(pose, opts.pose_up, opts.scale).facing(opts.pose_facing);
    let placed = id_place.from_network(&finite_in_network(pose_place.to_network(pose), "pose")?);
    if placed.iter().any(|p| !p.is_finite()) {
        return Err(BackendError::Input(
            "the pose mesh has non-finite coordinates in the identity's frame (are its \
             coordinates near the floating-point limit?)"
                .into(),
        ));
    }
    Ok(placed)
}

/// Squared lengths on the mesh (what rotation transfer and edge distortion measure) must not
/// overflow: a mesh whose bounding-box diagonal squared is beyond f32 is an input error.
fn measurable(points: &[Vec3], what: &str) -> Result<(), BackendError> {
    let lo = points
        .iter()
        .fold(Vec3::splat(f32::INFINITY), |a, p| a.min(*p));
    let hi = points
        .iter()
        .fold(Vec3::splat(f32::NEG_INFINITY), |a, p| a.max(*p));
    if (hi - lo).length_squared().is_finite() {
        Ok(())
    } else {
        Err(BackendError::Input(format!(
            "the {what} mesh is too large to measure (coordinates near the floating-point limit?)"
        )))
    }
}

/// The pose facing that, with vertex order as the correspondence, turns the pose mesh closest
/// to the identity as `opts` places it (least squares over corresponding vertices, both centred):
/// bodies of one template need no network to find how one is turned against the other, whatever
/// their poses. `opts.pose_facing` is ignored.
pub fn pose_facing_by_order(identity: &[Vec3], pose: &[Vec3], opts: &TransferOptions) -> Facing {
    let id_net = Placement::new(identity, opts.identity_up, opts.scale)
        .facing(opts.identity_facing)
        .to_network(identity);
    let pose_place = Placement::new(pose, opts.pose_up, opts.scale);
    let cost = |f: Facing| -> f64 {
        pose_place
            .facing(f)
            .to_network(pose)
            .iter()
            .zip(&id_net)
            .map(|(a, b)| f64::from(a.distance_squared(*b)))
            .sum()
    };
    Facing::ALL
        .into_iter()
        .map(|f| (cost(f), f))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(opts.identity_facing, |(_, f)| f)
}

/// Neighbours whose points are blended into one target: a vertex of a denser identity falls
/// between pose vertices, and one neighbour alone would snap it to the nearest.
const BLEND_NEIGHBOURS: usize = 4;

/// A learned correspondence: for every identity vertex, a point on the pose mesh and how far apart
/// the two were in canonical space (the matcher's doubt).
#[derive(Debug, Clone, PartialEq)]
pub struct Matches {
    pub targets: Vec<Vec3>,
    /// Canonical-space distance to the nearest pose vertex (metres of the template).
    pub distance: Vec<f32>,
}

impl Matches {
    /// Confidence per vertex in [0, 1] from the canonical distance: 1 up to `sure`, falling
    /// linearly to 0 at `3 * sure`.
    pub fn confidence(&self, sure: f32) -> Vec<f32> {
        let sure = sure.max(f32::MIN_POSITIVE);
        self.distance
            .iter()
            .map(|&d| (1.0 - (d - sure) / (2.0 * sure)).clamp(0.0, 1.0))
            .collect()
    }
}

/// Matches every identity vertex to the pose mesh through canonical coordinates (one per vertex of
/// each mesh, as the correspondence network gives them): the inverse-distance blend of the pose
/// points of its nearest canonical neighbours (inverse squared distance) (a KD-tree over the pose's coordinates).
/// `None` when a side is empty or the counts disagree.
pub fn match_canonical(
    identity_canonical: &[Vec3],
    pose_canonical: &[Vec3],
    pose_points: &[Vec3],
) -> Option<Matches> {
    if identity_canonical.is_empty()
        || pose_canonical.is_empty()
        || pose_canonical.len() != pose_points.len()
    {
        return None;
    }
    let coords: Vec<[f32; 3]> = pose_canonical.iter().map(|p| p.to_array()).collect();
    let tree: ImmutableKdTree<f32, u32, 3, 32> = ImmutableKdTree::new_from_slice(&coords);
    let k = NonZero::new(BLEND_NEIGHBOURS.min(coords.len())).unwrap_or(NonZero::<usize>::MIN);
    let mut targets = Vec::with_capacity(identity_canonical.len());
    let mut distance = Vec::with_capacity(identity_canonical.len());
    for q in identity_canonical {
        let found = tree.nearest_n::<SquaredEuclidean>(&q.to_array(), k);
        let nearest = found.first().map_or(f32::INFINITY, |n| n.distance.sqrt());
        // Shepard weights 1/d^2 (`distance` is squared), floored at 0.1 mm so an exact hit wins.
        let (mut sum, mut wsum) = (Vec3::ZERO, 0.0f32);
        for n in &found {
            let w = 1.0 / (n.distance + 1e-8);
            sum += pose_points[n.item as usize] * w;
            wsum += w;
        }
        targets.push(if wsum > 0.0 { sum / wsum } else { Vec3::NAN });
        distance.push(nearest);
    }
    Some(Matches { targets, distance })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::facing::Facing;
    use crate::transfer::{ScaleMode, UpAxis};

    #[test]
    fn modes_round_trip_through_text() {
        for c in Correspondence::ALL {
            assert_eq!(Correspondence::parse(c.as_str()), Some(c));
        }
        assert_eq!(Correspondence::parse("order"), None);
    }

    #[test]
    fn topology_is_shared_only_with_the_same_counts_and_triangles() {
        let t = [[0, 1, 2], [0, 2, 3]];
        assert_eq!(topology_mismatch(4, &t, 4, &t), None);
        assert!(topology_mismatch(4, &t, 5, &t)
            .unwrap()
            .contains("4 vertices"));
        assert!(topology_mismatch(4, &t, 4, &t[..1])
            .unwrap()
            .contains("2 triangles"));
        let other = [[0, 1, 2], [0, 3, 2]];
        assert!(topology_mismatch(4, &t, 4, &other)
            .unwrap()
            .contains("triangle 1"));
    }

    #[test]
    fn pose_lands_in_the_identity_frame() {
        let identity = vec![
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, 1.7),
            Vec3::new(0.3, 0.0, 0.8),
        ];
        // The same body, Y up, in centimetres, moved: placed back it is the identity.
        let pose: Vec<Vec3> = identity
            .iter()
            .map(|p| Vec3::new(p.x, p.z, -p.y) * 100.0 + Vec3::new(50.0, 0.0, 7.0))
            .collect();
        let opts = TransferOptions {
            identity_up: UpAxis::Z,
            pose_up: UpAxis::Y,
            identity_facing: Facing::PlusZ,
            pose_facing: Facing::PlusZ,
            scale: ScaleMode::Auto,
            weld: true,
        };
        let back = pose_in_identity_frame(&identity, &pose, &opts).unwrap();
        let mut huge = identity.clone();
        huge[0] = Vec3::splat(3.0e38);
        let err = pose_in_identity_frame(&huge, &pose, &opts).unwrap_err();
        assert!(err.to_string().contains("floating-point limit"), "{err}");
        for (a, b) in back.iter().zip(&identity) {
            assert!(a.distance(*b) < 1e-4, "{a} vs {b}");
        }
    }

    #[test]
    fn the_pose_facing_by_order_undoes_a_quarter_turn() {
        let identity: Vec<Vec3> = (0..40)
            .map(|i| {
                let t = i as f32 * 0.3;
                Vec3::new(0.2 * t.cos(), 0.1 * t.sin() + 0.05, i as f32 * 0.04)
            })
            .collect();
        let opts = TransferOptions::reference();
        for f in Facing::ALL {
            // The body turned so that it faces `f`: the facing found is `f`.
            let pose: Vec<Vec3> = identity
                .iter()
                .map(|&p| crate::facing::quarter_turns(p, 4 - f.turns()))
                .collect();
            assert_eq!(pose_facing_by_order(&identity, &pose, &opts), f);
        }
    }

    #[test]
    fn canonical_matching_finds_the_matching_vertex() {
        let canon: Vec<Vec3> = (0..50)
            .map(|i| Vec3::new(i as f32 * 0.1, (i % 7) as f32 * 0.05, 0.0))
            .collect();
        let pose: Vec<Vec3> = canon.iter().map(|p| *p * 2.0 + Vec3::Z).collect();
        // The pose mesh in another vertex order.
        let order: Vec<usize> = (0..50).rev().collect();
        let pc: Vec<Vec3> = order.iter().map(|&i| canon[i]).collect();
        let pp: Vec<Vec3> = order.iter().map(|&i| pose[i]).collect();
        let m = match_canonical(&canon, &pc, &pp).unwrap();
        for (t, p) in m.targets.iter().zip(&pose) {
            assert!(t.distance(*p) < 1e-3, "{t} vs {p}");
        }
        assert!(m.distance.iter().all(|&d| d < 1e-6));
        assert!(m.confidence(0.02).iter().all(|&c| c == 1.0));
        let far = Matches {
            targets: vec![Vec3::ZERO; 3],
            distance: vec![0.01, 0.04, 0.07],
        };
        assert_eq!(far.confidence(0.02), vec![1.0, 0.5, 0.0]);
        assert!(match_canonical(&canon, &pc, &pp[1..]).is_none());
        assert!(match_canonical(&[], &pc, &pp).is_none());
    }
}
