//! Facing read from the body's own shape, before any network runs: where a standing body's feet
//! point. Toes reach forward of the ankles by a good part of a foot's length, so on a body that
//! stands with straight legs the feet's centre lies ahead of the shins'.
//!
//! Only bodies that clearly stand are judged; anything else is left to the network
//! ([`super::detect_facing`]). Measured on the kit (Python prototype over every third kit
//! identity's rest shape, and 60 posed bodies from each of the seen, unseen, wide-unseen and
//! train_ext pose sets): rest shapes 53 of 53 right; posed bodies all left undecided (0 wrong), as
//! bent or lifted legs fail the straightness test. Without the straightness test, 5% of posed bodies
//! were judged wrongly with confidence.

use super::{quarter_turns, Facing};
use glam::Vec3;
use npt_mesh::UpAxis;

/// Height bands (fractions of the body's height from its lowest point): the feet, then three
/// stacked leg bands whose centres must lie on one vertical line for the body to count as standing.
const FEET: (f32, f32) = (0.0, 0.04);
const SHINS: (f32, f32) = (0.08, 0.20);
const KNEES: (f32, f32) = (0.20, 0.30);
const THIGHS: (f32, f32) = (0.30, 0.42);

/// The feet's offset ahead of the shins, as a fraction of the height, that counts as a clear
/// direction: 0.02-0.08 (kit rest shapes: median 0.046, about 8 cm on a 1.7 m body; larger
/// offsets come from bodies whose lowest part is not two feet).
const OFFSET: (f32, f32) = (0.02, 0.08);

/// The largest horizontal step between the centres of successive leg bands, as a fraction of the
/// height, of a standing body (straight legs).
const STRAIGHTNESS: f32 = 0.03;

/// The largest angle between the feet's direction and the nearest of the four facings.
const MAX_ANGLE_DEG: f32 = 20.0;

/// What the shape says about a body's facing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeFacing {
    pub facing: Facing,
    /// The feet's offset ahead of the shins, a fraction of the height.
    pub offset: f32,
    /// Angle between the feet's direction and `facing`'s front, degrees.
    pub angle_deg: f32,
}

/// The facing of a standing body from its feet, or `None` when the shape does not say (not
/// standing with straight legs, no clear feet, or a direction between two facings). `up` is the
/// mesh's up axis; triangles weigh the bands by area, so the mesh's density does not matter.
pub fn facing_from_shape(
    points: &[Vec3],
    triangles: &[[u32; 3]],
    up: UpAxis,
) -> Option<ShapeFacing> {
    let net: Vec<Vec3> = points.iter().map(|&p| up.to_network(p)).collect();
    let (lo, height) = super::z_extent(&net)?;
    // Area-weighted centres of each band, horizontally.
    let bands = [FEET, SHINS, KNEES, THIGHS];
    let mut sums = [(Vec3::ZERO, 0.0f32); 4];
    let vertex = |i: u32| net.get(i as usize).copied();
    for t in triangles {
        let (Some(a), Some(b), Some(c)) = (vertex(t[0]), vertex(t[1]), vertex(t[2])) else {
            return None;
        };
        let area = 0.5 * (b - a).cross(c - a).length();
        let centre = (a + b + c) / 3.0;
        let h = (centre.z - lo) / height;
        for (k, (from, to)) in bands.iter().enumerate() {
            if h >= *from && h < *to {
                sums[k].0 += Vec3::new(centre.x, centre.y, 0.0) * area;
                sums[k].1 += area;
            }
        }
    }
    let mut centres = [Vec3::ZERO; 4];
    for (k, (sum, area)) in sums.iter().enumerate() {
        if area.is_nan() || *area <= 0.0 {
            return None;
        }
        centres[k] = *sum / *area;
    }
    let [feet, shins, knees, thighs] = centres;
    let straight = shins.distance(knees).max(knees.distance(thighs)) / height;
    let forward = (feet - shins) / height;
    let offset = forward.length();
    if !(straight <= STRAIGHTNESS && (OFFSET.0..=OFFSET.1).contains(&offset)) {
        return None;
    }
    // The facing whose turn brings the feet's direction closest to the network's front (-Y).
    let dir = forward / offset;
    let (facing, cos) = Facing::ALL
        .into_iter()
        .map(|f| (f, -quarter_turns(dir, f.turns()).y))
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let angle_deg = cos.clamp(-1.0, 1.0).acos().to_degrees();
    (angle_deg <= MAX_ANGLE_DEG).then_some(ShapeFacing {
        facing,
        offset,
        angle_deg,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stick figure of boxes, Z up, facing -Y (the network's front): two straight legs on feet
    /// that reach forward, a torso and a head.
    fn figure(toes_forward: f32, knee_bend: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut points = Vec::new();
        let mut triangles = Vec::new();
        let mut cuboid = |lo: Vec3, hi: Vec3| {
            let base = points.len() as u32;
            for k in 0..8 {
                points.push(Vec3::new(
                    if k & 1 == 0 { lo.x } else { hi.x },
                    if k & 2 == 0 { lo.y } else { hi.y },
                    if k & 4 == 0 { lo.z } else { hi.z },
                ));
            }
            for f in [
                [0, 2, 1],
                [1, 2, 3],
                [4, 5, 6],
                [5, 7, 6],
                [0, 1, 4],
                [1, 5, 4],
                [2, 6, 3],
                [3, 6, 7],
                [0, 4, 2],
                [2, 4, 6],
                [1, 3, 5],
                [3, 7, 5],
            ] {
                triangles.push(f.map(|i: u32| base + i));
            }
        };
        for side in [-0.1f32, 0.1] {
            // Foot: 0-6 cm high, from 5 cm behind the shin to `toes_forward` ahead (-Y).
            cuboid(
                Vec3::new(side - 0.04, -toes_forward, 0.0),
                Vec3::new(side + 0.04, 0.05, 0.06),
            );
            // Lower leg from the ankle to the knee, upper leg to the hip; `knee_bend` moves the
            // knee forward (a bent leg).
            cuboid(
                Vec3::new(side - 0.05, -0.05, 0.06),
                Vec3::new(side + 0.05, 0.05, 0.45),
            );
            cuboid(
                Vec3::new(side - 0.06, -0.06 - knee_bend, 0.45),
                Vec3::new(side + 0.06, 0.06 - knee_bend, 0.85),
            );
        }
        cuboid(Vec3::new(-0.18, -0.1, 0.85), Vec3::new(0.18, 0.1, 1.45));
        cuboid(Vec3::new(-0.1, -0.1, 1.45), Vec3::new(0.1, 0.12, 1.7));
        (points, triangles)
    }

    #[test]
    fn a_standing_figure_faces_where_its_feet_point() {
        let (points, triangles) = figure(0.2, 0.0);
        let found = facing_from_shape(&points, &triangles, UpAxis::Z).expect("decided");
        assert_eq!(found.facing, Facing::PlusZ);
        // Turned by quarter turns the answer follows: a body turned by `turns` faces the facing
        // whose turn undoes it.
        for f in Facing::ALL {
            let turned: Vec<Vec3> = points
                .iter()
                .map(|&p| quarter_turns(p, 4 - f.turns()))
                .collect();
            let got = facing_from_shape(&turned, &triangles, UpAxis::Z).expect("decided");
            assert_eq!(got.facing, f, "{got:?}");
        }
        // Y up (glTF): the same body.
        let y_up: Vec<Vec3> = points.iter().map(|&p| UpAxis::Y.from_network(p)).collect();
        assert_eq!(
            facing_from_shape(&y_up, &triangles, UpAxis::Y)
                .unwrap()
                .facing,
            Facing::PlusZ
        );
    }

    #[test]
    fn unclear_shapes_are_left_undecided() {
        // Feet that do not reach forward; a bent leg; degenerate input.
        let (p, t) = figure(0.05, 0.0);
        assert_eq!(facing_from_shape(&p, &t, UpAxis::Z), None);
        let (p, t) = figure(0.2, 0.25);
        assert_eq!(facing_from_shape(&p, &t, UpAxis::Z), None);
        assert_eq!(facing_from_shape(&[], &[], UpAxis::Z), None);
        let (p, mut t) = figure(0.2, 0.0);
        t.push([0, 1, 10_000]);
        assert_eq!(
            facing_from_shape(&p, &t, UpAxis::Z),
            None,
            "a bad index is no answer"
        );
    }
}
