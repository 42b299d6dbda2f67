//! Facing between two bodies of one template, read through their vertex order: the yaw of a
//! robust rigid fit of one onto the other.
//!
//! A least-squares fit over every vertex is the trap this replaces: two *different poses* of one
//! template can line up better turned than straight (raised arms of one against spread legs of
//! the other), and a whole-body least-squares turn then picks a quarter turn for bodies that both
//! face the same way (issue 35: 2 of 5 random kit pairs came out turned). A robust fit (bounded
//! loss, a few centimetres wide) is carried by the vertices that do line up, the torso, head and
//! pelvis, which the pose moves least, and ignores the limbs that the pose moves most.

use glam::{Mat3, Quat, Vec3};

/// Yaw candidates tried, one every 360 / `YAW_STEPS` degrees, before the best one is refined.
const YAW_STEPS: usize = 72;

/// Vertices the fit reads at most (evenly strided): the torso alone has thousands on any body mesh.
const SAMPLE: usize = 2048;

/// Width of the robust loss as a fraction of the identity's height (about 8 cm on a 1.7 m body):
/// wider than two bodies' shape difference over the torso, narrower than a moved limb.
const LOSS_WIDTH: f32 = 0.05;

/// The largest yaw (degrees) between a found turn and the nearest quarter turn that still counts as
/// that quarter turn. Kit poses turn the root by at most 15 degrees (docs/DATA.md, wide set); over
/// the kit's 216 benchmark pairs with the pose turned each quarter way (864 fits,
/// `cargo run --release -p npt-body --example order_yaw`), the found yaw lay at most 26.6 degrees
/// from the true turn, and every fit named the true turn.
pub const QUARTER_TOLERANCE_DEG: f32 = 35.0;

/// How much lower (robust cost) the best fit must be than the best fit at another turn for the
/// turn to count as decided. In the 864 fits above the ratio was at most 0.94 (0 where every start
/// ended at one turn, 85 of them).
pub const ORDER_MARGIN: f64 = 0.97;

/// What the robust fit found: the pose's yaw against the identity, and how sure it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrderYaw {
    /// Counter-clockwise yaw (degrees, in (-180, 180]) that lines the pose up with the identity.
    pub yaw_deg: f32,
    /// Quarter turns (counter-clockwise) nearest to `yaw_deg`.
    pub turns: u8,
    /// The best fit's robust cost: the share of the surface (0-1) that does not line up.
    pub cost: f64,
    /// Robust cost of the best fit over that of the best fit at least 45 degrees from it, each
    /// refined from its quarter turn's best start (lower is clearer; 1 is a tie; 0 when every
    /// start ends at the same turn).
    pub ratio: f64,
}

impl OrderYaw {
    /// Whether the fit names one quarter turn: its yaw lies near it and no other yaw comes close.
    pub fn decided(&self) -> bool {
        let off = self.yaw_deg - 90.0 * f32::from(self.turns);
        let off = (off + 180.0).rem_euclid(360.0) - 180.0;
        off.abs() <= QUARTER_TOLERANCE_DEG && self.ratio < ORDER_MARGIN
    }
}

/// The yaw about Z that lines `pose` up with `identity`, both in the network's frame (Z up) and
/// in one vertex order. `triangles` (of either mesh: they share them) weigh each vertex by its
/// surface area, so a template's dense hands or face do not outweigh its torso; empty, every
/// vertex counts alike. `None` when the meshes differ in length, are empty, or have no height.
pub fn yaw_by_order(identity: &[Vec3], pose: &[Vec3], triangles: &[[u32; 3]]) -> Option<OrderYaw> {
    yaw_by_order_with(identity, pose, triangles, LOSS_WIDTH)
}

/// [`yaw_by_order`] with the loss width as a fraction of the identity's height.
pub fn yaw_by_order_with(
    identity: &[Vec3],
    pose: &[Vec3],
    triangles: &[[u32; 3]],
    width: f32,
) -> Option<OrderYaw> {
    if identity.len() != pose.len() || identity.is_empty() {
        return None;
    }
    let area = vertex_areas(identity, triangles);
    let step = identity.len().div_ceil(SAMPLE).max(1);
    let id: Vec<Vec3> = identity.iter().step_by(step).copied().collect();
    let po: Vec<Vec3> = pose.iter().step_by(step).copied().collect();
    let mut mass: Vec<f32> = area.iter().step_by(step).copied().collect();
    let total: f32 = mass.iter().sum();
    if !(total.is_finite() && total > 0.0) {
        return None;
    }
    mass.iter_mut().for_each(|m| *m /= total);
    let height = super::height(&id)?;
    let fit = RobustFit {
        identity: &id,
        pose: &po,
        mass: &mass,
        width2: (width * height).powi(2),
    };
    let costs: Vec<(f32, f64)> = (0..YAW_STEPS)
        .map(|k| {
            let yaw = k as f32 * 360.0 / YAW_STEPS as f32;
            let rot = Quat::from_rotation_z(yaw.to_radians());
            let t = fit.translation(rot);
            (yaw, fit.cost(rot, t))
        })
        .collect();
    // Each quarter turn's basin (its yaw +-45 degrees) refined from its best grid yaw, in 3-D:
    // a bent or twisted torso lines up only once tilted too. The basins' costs then compare
    // the four candidate turns directly.
    let basins: Vec<(f32, f64)> = (0..4u8)
        .filter_map(|k| {
            let (start, _) = costs
                .iter()
                .filter(|(y, _)| angle_between(*y, 90.0 * f32::from(k)) <= 45.0)
                .min_by(|a, b| a.1.total_cmp(&b.1))?;
            Some(fit.refine(*start))
        })
        .collect();
    let (best, cost) = basins.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1))?;
    let yaw = (best + 180.0).rem_euclid(360.0) - 180.0;
    let yaw = if yaw == -180.0 { 180.0 } else { yaw };
    let turns = ((yaw / 90.0).round() as i32).rem_euclid(4) as u8;
    // The best of the other turns: the rival a wrong decision would have taken.
    let rival = basins
        .iter()
        .filter(|(y, _)| angle_between(*y, yaw) >= 45.0)
        .map(|b| b.1)
        .fold(f64::INFINITY, f64::min);
    Some(OrderYaw {
        yaw_deg: yaw,
        turns,
        cost,
        // Every start refined to this turn: no rival at all.
        ratio: if rival.is_infinite() {
            0.0
        } else if rival > 0.0 {
            cost / rival
        } else {
            1.0
        },
    })
}

/// Each vertex's share of the surface (a third of its triangles' areas); every vertex alike where
/// there are no usable triangles.
fn vertex_areas(points: &[Vec3], triangles: &[[u32; 3]]) -> Vec<f32> {
    let mut area = vec![0.0f32; points.len()];
    for t in triangles {
        let corner = |k: usize| points.get(t[k] as usize);
        let (Some(a), Some(b), Some(c)) = (corner(0), corner(1), corner(2)) else {
            continue;
        };
        let third = (*b - *a).cross(*c - *a).length() / 6.0;
        if third.is_finite() {
            for &i in t {
                area[i as usize] += third;
            }
        }
    }
    let total: f32 = area.iter().sum();
    if total.is_finite() && total > 0.0 {
        area
    } else {
        vec![1.0; points.len()]
    }
}

/// Unsigned angle between two yaws, degrees in [0, 180].
fn angle_between(a: f32, b: f32) -> f32 {
    ((a - b + 180.0).rem_euclid(360.0) - 180.0).abs()
}

/// A rigid motion fitted with a bounded (Geman-McClure) loss, each point weighed by its mass.
struct RobustFit<'a> {
    identity: &'a [Vec3],
    pose: &'a [Vec3],
    /// Each point's share of the surface (summing to 1).
    mass: &'a [f32],
    /// Squared loss width.
    width2: f32,
}

impl RobustFit<'_> {
    /// Per point: the pose point moved by `rot` (not yet by `t`), its identity point, its mass and
    /// its squared residual.
    fn residuals(&self, rot: Quat, t: Vec3) -> impl Iterator<Item = (Vec3, Vec3, f32, f32)> + '_ {
        self.pose
            .iter()
            .zip(self.identity)
            .zip(self.mass)
            .map(move |((p, q), m)| {
                let moved = rot * *p;
                (moved, *q, *m, (moved + t - *q).length_squared())
            })
    }

    /// Mass-weighted Geman-McClure loss in [0, 1]: the share of the surface that does not line up.
    fn cost(&self, rot: Quat, t: Vec3) -> f64 {
        self.residuals(rot, t)
            .map(|(_, _, m, r2)| f64::from(m * r2 / (r2 + self.width2)))
            .sum()
    }

    /// The re-weighting of one point: its mass times the loss's weight at its residual.
    fn weight(&self, mass: f32, r2: f32) -> f32 {
        let d = r2 + self.width2;
        mass * self.width2 * self.width2 / (d * d)
    }

    /// The translation for one rotation by re-weighted means, from two starts (the placed
    /// centres, and the surfaces' mean offset: a crouching or kicking body moves its bounding-box
    /// centre away from its torso by more than the loss is wide), whichever ends lower.
    fn translation(&self, rot: Quat) -> Vec3 {
        let mean_offset: Vec3 = self
            .residuals(rot, Vec3::ZERO)
            .map(|(moved, q, m, _)| (q - moved) * m)
            .sum();
        [Vec3::ZERO, mean_offset]
            .map(|t| {
                let t = self.reweighted_translation(rot, t);
                (t, self.cost(rot, t))
            })
            .into_iter()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(Vec3::ZERO, |(t, _)| t)
    }

    fn reweighted_translation(&self, rot: Quat, mut t: Vec3) -> Vec3 {
        for _ in 0..6 {
            let (mut sum, mut total) = (Vec3::ZERO, 0.0f32);
            for (moved, q, m, r2) in self.residuals(rot, t) {
                let w = self.weight(m, r2);
                sum += (q - moved) * w;
                total += w;
            }
            if total <= f32::MIN_POSITIVE {
                break;
            }
            t = sum / total;
        }
        t
    }

    /// A rotation and translation refined together from the yaw `yaw` (re-weighted Gauss-Newton
    /// on a small turn per step), returned as its yaw (the twist about Z) and its cost.
    fn refine(&self, yaw: f32) -> (f32, f64) {
        let mut rot = Quat::from_rotation_z(yaw.to_radians());
        let mut t = self.translation(rot);
        for _ in 0..15 {
            let moved: Vec<(Vec3, Vec3, f32)> = self
                .residuals(rot, t)
                .map(|(a, q, m, r2)| (a, q, self.weight(m, r2)))
                .collect();
            let total: f32 = moved.iter().map(|x| x.2).sum();
            if total <= f32::MIN_POSITIVE {
                break;
            }
            let ca = moved.iter().map(|(a, _, w)| *a * *w).sum::<Vec3>() / total;
            let cq = moved.iter().map(|(_, q, w)| *q * *w).sum::<Vec3>() / total;
            // Normal equations of a small turn w: sum w_i |(a_i + w x a_i) - b_i|^2, centred;
            // k = [a]x, so a + w x a = a - k w.
            let (mut h, mut g) = (Mat3::ZERO, Vec3::ZERO);
            for (a, q, w) in &moved {
                let (a, b) = (*a - ca, *q - cq);
                let k = Mat3::from_cols(
                    Vec3::new(0.0, a.z, -a.y),
                    Vec3::new(-a.z, 0.0, a.x),
                    Vec3::new(a.y, -a.x, 0.0),
                );
                h += (k.transpose() * k) * *w;
                g += k.transpose() * (a - b) * *w;
            }
            if h.determinant().abs() <= f32::EPSILON * total {
                break;
            }
            let step = h.inverse() * g;
            let angle = step.length();
            if angle.is_finite() && angle > 0.0 {
                rot = (Quat::from_axis_angle(step / angle, angle) * rot).normalize();
            }
            let mean_pose = self
                .pose
                .iter()
                .zip(&moved)
                .map(|(p, (_, _, w))| *p * *w)
                .sum::<Vec3>()
                / total;
            t = cq - rot * mean_pose;
            if angle.is_nan() || angle <= 1e-5 {
                break;
            }
        }
        // The turn about the up axis of a swing-twist split (the twist about Z): a body that
        // also bends or leans keeps its yaw.
        let yaw = (2.0 * rot.z.atan2(rot.w)).to_degrees();
        (yaw, self.cost(rot, t))
    }
}

#[cfg(test)]
mod tests {
    use super::super::quarter_turns;
    use super::*;

    fn turned(points: &[Vec3], turns: u8) -> Vec<Vec3> {
        points.iter().map(|&p| quarter_turns(p, turns)).collect()
    }

    /// A body-like point cloud (Z up, facing -Y): a torso column, a head, two arms and two legs,
    /// with `arms` raising the arms and `legs` spreading the legs (a different pose of the same
    /// template, vertex order shared).
    fn body(arms: f32, legs: f32) -> Vec<Vec3> {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..12 {
                let a = j as f32 / 12.0 * std::f32::consts::TAU;
                let z = 0.8 + i as f32 / 40.0 * 0.7;
                pts.push(Vec3::new(0.17 * a.cos(), 0.10 * a.sin(), z));
            }
        }
        for j in 0..40 {
            let a = j as f32 / 40.0 * std::f32::consts::TAU;
            pts.push(Vec3::new(0.08 * a.cos(), 0.09 * a.sin() - 0.02, 1.62));
        }
        for side in [-1.0f32, 1.0] {
            for i in 0..30 {
                let s = i as f32 / 30.0 * 0.6;
                let dir = Vec3::new(side * arms.cos(), 0.0, -arms.sin());
                pts.push(Vec3::new(side * 0.2, 0.0, 1.4) + dir * s);
                let leg = Vec3::new(side * legs.sin(), 0.0, -legs.cos());
                pts.push(Vec3::new(side * 0.1, 0.0, 0.8) + leg * s * 1.3);
            }
        }
        pts
    }

    #[test]
    fn different_poses_facing_one_way_are_not_turned() {
        let a = body(1.2, 0.1);
        let b = body(-0.6, 0.6);
        let found = yaw_by_order(&a, &b, &[]).expect("fit");
        assert!(found.decided(), "{found:?}");
        assert_eq!(found.turns, 0, "{found:?}");
        assert!(found.yaw_deg.abs() < 3.0, "{found:?}");
    }

    #[test]
    fn a_turned_file_is_found_by_its_quarter_turn() {
        let a = body(0.3, 0.1);
        let b = body(-0.4, 0.5);
        for k in 0..4u8 {
            // The pose file turned by -k quarter turns needs k turns back.
            let pose = turned(&b, (4 - k) % 4);
            let found = yaw_by_order(&a, &pose, &[]).expect("fit");
            assert!(found.decided(), "{k}: {found:?}");
            assert_eq!(found.turns, k, "{found:?}");
        }
    }

    #[test]
    fn a_yaw_between_quarter_turns_is_not_decided() {
        let a = body(0.3, 0.1);
        let rot = glam::Quat::from_rotation_z(45f32.to_radians());
        let b: Vec<Vec3> = body(0.3, 0.1).iter().map(|&p| rot * p).collect();
        let found = yaw_by_order(&a, &b, &[]).expect("fit");
        assert!((found.yaw_deg + 45.0).abs() < 2.0, "{found:?}");
        assert!(!found.decided(), "{found:?}");
    }

    #[test]
    fn meshes_of_different_lengths_or_empty_give_none() {
        let a = body(0.3, 0.1);
        assert!(yaw_by_order(&a, &a[1..], &[]).is_none());
        assert!(yaw_by_order(&[], &[], &[]).is_none());
        let flat = vec![Vec3::ZERO; 10];
        assert!(yaw_by_order(&flat, &flat, &[]).is_none());
    }
}
