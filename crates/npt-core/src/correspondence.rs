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
use crate::transfer::{finite_in_network, Placement, TransferOptions};
use glam::Vec3;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use npt_geom::facing::{yaw_by_order, Facing, OrderYaw};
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
    /// By vertex order when the meshes share a topology, else whichever of the network's and
    /// the learned routes' results lies closest to the pose mesh's surface.
    Best,
    /// The body model fitted to both meshes and the identity re-skinned into the pose's fitted
    /// rotations; an error unless both meshes are bodies of the model's template (its topology).
    Fit,
}

impl Correspondence {
    pub const ALL: [Correspondence; 6] = [
        Self::Auto,
        Self::Index,
        Self::None,
        Self::Learned,
        Self::Best,
        Self::Fit,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Index => "index",
            Self::None => "none",
            Self::Learned => "learned",
            Self::Best => "best",
            Self::Fit => "fit",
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

/// The pose facing found through the vertex order, and what it was found by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrderFacing {
    pub facing: Facing,
    /// The robust fit's figures; `None` when it could not run (meshes of no height).
    pub found: Option<OrderYaw>,
}

impl OrderFacing {
    /// Whether the fit left the facing open (a yaw between quarter turns, or two yaws that fit
    /// alike): the facing is then the identity's, and reports say so.
    pub fn doubtful(&self) -> bool {
        !self.found.is_some_and(|f| f.decided())
    }

    /// Why the facing is doubtful, for report lines; `None` when it is not.
    pub fn doubt(&self) -> Option<String> {
        if !self.doubtful() {
            return None;
        }
        Some(match self.found {
            Some(f) => format!(
                "facing doubtful: the bodies line up best turned {:.0} degrees (cost ratio {:.2}); \
                 kept the identity's facing, pass --facing to choose",
                f.yaw_deg, f.ratio
            ),
            None => "facing doubtful: the meshes have no height to line up; kept the identity's \
                     facing, pass --facing to choose"
                .into(),
        })
    }
}

/// The pose facing that, with vertex order as the correspondence, lines the pose mesh up with the
/// identity as `opts` places it: the quarter turn nearest to the yaw of a robust rigid fit
/// ([`yaw_by_order`]), carried by the parts of the two bodies that line up (torso, head, pelvis),
/// so that two different poses of one template are not turned against each other by their limbs.
/// Where the fit does not name one quarter turn, the pose keeps the identity's facing (two bodies of
/// one template most often come from one tool) and [`OrderFacing::doubtful`] says so.
pub fn pose_facing_by_order(
    identity: &[Vec3],
    pose: &[Vec3],
    triangles: &[[u32; 3]],
    opts: &TransferOptions,
) -> OrderFacing {
    let id_net = Placement::new(identity, opts.identity_up, opts.scale)
        .facing(opts.identity_facing)
        .to_network(identity);
    let pose_net = Placement::new(pose, opts.pose_up, opts.scale).to_network(pose);
    let found = yaw_by_order(&id_net, &pose_net, triangles);
    let facing = match found {
        Some(f) if f.decided() => Facing::ALL
            .into_iter()
            .find(|c| c.turns() == f.turns)
            .unwrap_or(opts.identity_facing),
        _ => opts.identity_facing,
    };
    OrderFacing { facing, found }
}

/// Neighbours whose points are blended into one target: a vertex of a denser identity falls
/// between pose vertices, and one neighbour alone would snap it to the nearest.
pub const BLEND_NEIGHBOURS: usize = 4;

/// A learned correspondence: for every identity vertex, the pose vertices it falls between (with
/// their blend weights) and how far apart the two were in canonical space (the matcher's doubt).
/// Found once per pose mesh and applied to every frame of it ([`Matches::targets`]): frames of one
/// animation share their vertices, so the correspondence holds across them.
#[derive(Debug, Clone, PartialEq)]
pub struct Matches {
    /// Pose-vertex indices per identity vertex (unused slots have weight 0).
    pub neighbours: Vec<[u32; BLEND_NEIGHBOURS]>,
    /// Blend weights per identity vertex, summing to 1.
    pub weights: Vec<[f32; BLEND_NEIGHBOURS]>,
    /// Canonical-space distance to the nearest pose vertex (metres of the template).
    pub distance: Vec<f32>,
    /// Vertex count of the pose mesh the indices point into.
    pub pose_vertices: usize,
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

    /// The matched point of every identity vertex on one frame of the pose mesh (its points in
    /// the pose's vertex order, in any frame: the blend is affine). `None` when the frame does
    /// not have the matched mesh's vertex count.
    pub fn targets(&self, pose_points: &[Vec3]) -> Option<Vec<Vec3>> {
        if pose_points.len() != self.pose_vertices {
            return None;
        }
        Some(
            self.neighbours
                .iter()
                .zip(&self.weights)
                .map(|(n, w)| {
                    n.iter().zip(w).fold(Vec3::ZERO, |acc, (&i, &w)| {
                        acc + pose_points[i as usize] * w
                    })
                })
                .collect(),
        )
    }
}

/// Matches every identity vertex to the pose mesh through canonical coordinates (one per vertex of
/// each mesh, as the correspondence network gives them): a KD-tree (kiddo) over the pose's
/// coordinates, and each identity vertex blended from its nearest canonical neighbours by
/// inverse squared distance (Shepard weights). `None` when a side is empty or holds a non-finite
/// coordinate.
pub fn match_canonical(identity_canonical: &[Vec3], pose_canonical: &[Vec3]) -> Option<Matches> {
    let id: Vec<[f32; 3]> = identity_canonical.iter().map(|p| p.to_array()).collect();
    let pose: Vec<[f32; 3]> = pose_canonical.iter().map(|p| p.to_array()).collect();
    nearest_blend(&id, &pose)
}

/// Matches in the joint space of position and canonical coordinate: identity vertex i at its
/// current guess `identity_points[i]` (e.g. a first transfer, in the pose's frame) with canonical
/// coordinate c_i against pose vertex j at `pose_points[j]` with c_j, distance
/// `|x_i - p_j|^2 + weight^2 |c_i - c_j|^2`. A match that the canonical coordinates alone got
/// slightly wrong is pulled onto the pose's surface where the guess lies; `distance` is the joint
/// distance. `None` as [`match_canonical`], or when the lengths disagree.
pub fn match_joint(
    identity_points: &[Vec3],
    identity_canonical: &[Vec3],
    pose_points: &[Vec3],
    pose_canonical: &[Vec3],
    weight: f32,
) -> Option<Matches> {
    if identity_points.len() != identity_canonical.len()
        || pose_points.len() != pose_canonical.len()
    {
        return None;
    }
    let joint = |p: &[Vec3], c: &[Vec3]| -> Vec<[f32; 6]> {
        p.iter()
            .zip(c)
            .map(|(p, c)| {
                let c = *c * weight;
                [p.x, p.y, p.z, c.x, c.y, c.z]
            })
            .collect()
    };
    nearest_blend(
        &joint(identity_points, identity_canonical),
        &joint(pose_points, pose_canonical),
    )
}

/// The blend of each query's nearest `points` (Shepard weights), in `D` dimensions.
fn nearest_blend<const D: usize>(queries: &[[f32; D]], points: &[[f32; D]]) -> Option<Matches> {
    let finite = |c: &[[f32; D]]| !c.is_empty() && c.iter().flatten().all(|v| v.is_finite());
    if !finite(queries) || !finite(points) || points.len() > u32::MAX as usize {
        return None;
    }
    let tree: ImmutableKdTree<f32, u32, D, 32> = ImmutableKdTree::new_from_slice(points);
    let k = NonZero::new(BLEND_NEIGHBOURS.min(points.len())).unwrap_or(NonZero::<usize>::MIN);
    let n = queries.len();
    let (mut neighbours, mut weights, mut distance) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for q in queries {
        let found = tree.nearest_n::<SquaredEuclidean>(q, k);
        distance.push(found.first().map_or(f32::INFINITY, |n| n.distance.sqrt()));
        // `distance` is squared; floored at 0.1 mm so an exact hit wins without dividing by 0.
        let mut idx = [0u32; BLEND_NEIGHBOURS];
        let mut w = [0f32; BLEND_NEIGHBOURS];
        for (slot, n) in found.iter().enumerate().take(BLEND_NEIGHBOURS) {
            idx[slot] = n.item;
            w[slot] = 1.0 / (n.distance + 1e-8);
        }
        let sum: f32 = w.iter().sum();
        w.iter_mut().for_each(|w| *w /= sum);
        neighbours.push(idx);
        weights.push(w);
    }
    Some(Matches {
        neighbours,
        weights,
        distance,
        pose_vertices: points.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::ScaleMode;
    use npt_geom::facing::Facing;
    use npt_mesh::UpAxis;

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
                .map(|&p| npt_geom::facing::quarter_turns(p, 4 - f.turns()))
                .collect();
            let found = pose_facing_by_order(&identity, &pose, &[], &opts);
            assert_eq!(found.facing, f, "{found:?}");
            assert!(!found.doubtful(), "{found:?}");
        }
        // A shape that every quarter turn fits equally (points on the vertical axis) keeps the
        // identity's facing, whatever it is, and says it is doubtful.
        let pole: Vec<Vec3> = (0..40)
            .map(|i| Vec3::new(0.0, 0.0, i as f32 * 0.04))
            .collect();
        for f in Facing::ALL {
            let o = TransferOptions {
                identity_facing: f,
                ..opts
            };
            let found = pose_facing_by_order(&pole, &pole, &[], &o);
            assert_eq!(found.facing, f);
            assert!(
                found.doubt().is_some_and(|d| d.contains("doubtful")),
                "{found:?}"
            );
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
        let m = match_canonical(&canon, &pc).unwrap();
        let targets = m.targets(&pp).unwrap();
        for (t, p) in targets.iter().zip(&pose) {
            assert!(t.distance(*p) < 1e-3, "{t} vs {p}");
        }
        assert!(m.distance.iter().all(|&d| d < 1e-6));
        assert!(m.confidence(0.02).iter().all(|&c| c == 1.0));
        // Another frame of the same pose mesh: the same blend, applied to its points.
        let moved: Vec<Vec3> = pp.iter().map(|p| *p + Vec3::X).collect();
        let t2 = m.targets(&moved).unwrap();
        assert!(t2
            .iter()
            .zip(&targets)
            .all(|(a, b)| a.distance(*b + Vec3::X) < 1e-4));
        assert!(m.targets(&pp[1..]).is_none(), "another vertex count");
        let far = Matches {
            distance: vec![0.01, 0.04, 0.07],
            ..m
        };
        assert_eq!(far.confidence(0.02), vec![1.0, 0.5, 0.0]);
        assert!(match_canonical(&[], &pc).is_none());
        assert!(match_canonical(&canon, &[Vec3::NAN]).is_none());
    }
}
