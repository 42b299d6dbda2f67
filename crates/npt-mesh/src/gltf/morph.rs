//! The morph targets of an animation as [`super::sequence_to_gltf_bytes`] writes them, and the
//! weights that play them (STEP keys, one per frame).
//!
//! Float output: one target per frame (its displacements and normal deltas), weight 1 at its key.
//!
//! Quantized output (`KHR_mesh_quantization`) has two kinds of frame:
//! - A **full** frame is a target of int16 displacements and int8 normal deltas. A normal delta is a
//!   difference of unit vectors, each component in [-2, 2], where int8 holds [-1, 1]; clamping would
//!   shade wrongly wherever a frame turned a normal far (6-21% of the vertices of every frame of the
//!   sample animation), so where the target clamped anything a second target of the same frame
//!   (`frame_NNNNN_normals`, positions pointing at one shared zero accessor) holds the rest as a
//!   sparse accessor over those vertices only.
//! - An odd frame between two full ones may be written as **their mean** (weight 1/2 on each
//!   neighbour's targets at its key) plus what the mean misses: an int8 position residual
//!   (`frame_NNNNN_residual`) whose scale is its weight, and a sparse int8 normal correction
//!   (`frame_NNNNN_normals`) over the vertices where the mean's normal delta is half an int8 step
//!   or more off. That is 4 bytes per vertex instead of 12, and it is used only where it holds
//!   every position as precisely as a full frame: the residual's largest component at most 127
//!   int16 steps, so its int8 step is at most the int16 one. Other odd frames are full.
//!
//! Either way every position component is within half an int16 step of the float value and every
//! normal-delta component within half an int8 step. Smooth motion qualifies: on the sample
//! animation (121 frames at 30 fps) 53 of 60 odd frames do.

use super::write::{snorm8, GltfBuilder, Quantizer};
use glam::Vec3;
use serde_json::{json, Value};

/// Quantized normal-delta entries of a sparse accessor: (vertex, value).
type SparseSnorm8 = Vec<(u32, [i8; 3])>;

/// The morph targets of an animation, their names, and where their weights are not 0.
#[derive(Default)]
pub(super) struct FrameTargets {
    pub targets: Vec<Value>,
    pub names: Vec<String>,
    /// Per target: (frame, weight) at every frame key where its weight is not 0.
    keys: Vec<Vec<(usize, f32)>>,
    /// Shared all-zero accessors for targets that move no vertex or turn no normal, once written.
    zero_positions: Option<usize>,
    zero_normals: Option<usize>,
}

/// A full quantized frame, and what a reader gets back from it.
struct Full {
    position: Vec<[i16; 3]>,
    normal: Vec<[i8; 3]>,
    rest: SparseSnorm8,
    dp: Vec<Vec3>,
    dn: Vec<Vec3>,
}

/// An odd frame written as the mean of its neighbours plus what the mean misses.
struct Between {
    /// The position residual divided by its largest component, as int8, and the weight that
    /// scales it back (see [`between`]); `None` where the mean is exact.
    residual: Option<(Vec<[i8; 3]>, f32)>,
    normal_fix: SparseSnorm8,
}

fn from_snorm8(c: [i8; 3]) -> Vec3 {
    Vec3::from(c.map(|x| (f32::from(x) / 127.0).max(-1.0)))
}

/// The delta clamped to [-1, 1] and, where that clamped, the rest (each component again within
/// [-1, 1]).
fn split_normal_delta(dn: &[Vec3]) -> (Vec<[i8; 3]>, SparseSnorm8) {
    let mut clamped = Vec::with_capacity(dn.len());
    let mut rest = Vec::new();
    for (v, d) in dn.iter().enumerate() {
        let c = d.clamp(Vec3::splat(-1.0), Vec3::splat(1.0));
        clamped.push(snorm8(c));
        let r = snorm8(*d - c);
        if r != [0; 3] {
            rest.push((v as u32, r));
        }
    }
    (clamped, rest)
}

impl Full {
    fn new(q: &Quantizer, dp: &[Vec3], dn: &[Vec3]) -> Self {
        let position: Vec<[i16; 3]> = dp.iter().map(|d| q.displacement(*d)).collect();
        let (normal, rest) = split_normal_delta(dn);
        let back_dp = position.iter().map(|p| q.displacement_of(*p)).collect();
        let mut back_dn: Vec<Vec3> = normal.iter().map(|n| from_snorm8(*n)).collect();
        for (v, r) in &rest {
            back_dn[*v as usize] += from_snorm8(*r);
        }
        Self {
            position,
            normal,
            rest,
            dp: back_dp,
            dn: back_dn,
        }
    }
}

/// Frame displacements `dp` and normal deltas `dn` as the mean of two full frames plus
/// corrections, if that keeps a full frame's precision (see the module note).
fn between(q: &Quantizer, prev: &Full, next: &Full, dp: &[Vec3], dn: &[Vec3]) -> Option<Between> {
    let residual: Vec<Vec3> = dp
        .iter()
        .zip(prev.dp.iter().zip(&next.dp))
        .map(|(d, (a, b))| *d - (*a + *b) * 0.5)
        .collect();
    let reach = residual
        .iter()
        .map(|r| r.abs().max_element())
        .fold(0.0f32, f32::max);
    // `f32::max` skips NaN, so finiteness is checked on its own.
    if !residual.iter().all(|r| r.is_finite()) || reach / 127.0 > q.scale / 32767.0 {
        return None;
    }
    let mut normal_fix = Vec::new();
    for (v, (d, (a, b))) in dn.iter().zip(prev.dn.iter().zip(&next.dn)).enumerate() {
        let e = *d - (*a + *b) * 0.5;
        if !e.is_finite() || e.abs().max_element() > 1.0 {
            return None;
        }
        let c = snorm8(e);
        if c != [0; 3] {
            normal_fix.push((v as u32, c));
        }
    }
    // Stored as residual / reach in [-1, 1]; the weight reach / scale undoes both that and the
    // node's dequantizing scale.
    let residual = (reach > 0.0).then(|| {
        (
            residual.iter().map(|r| snorm8(*r / reach)).collect(),
            reach / q.scale,
        )
    });
    Some(Between {
        residual,
        normal_fix,
    })
}

impl FrameTargets {
    /// One float target per frame: displacements `dps[k]` and normal deltas `normal_delta(k)`.
    pub fn float(
        b: &mut GltfBuilder,
        dps: &[Vec<Vec3>],
        normal_delta: &dyn Fn(usize) -> Vec<Vec3>,
    ) -> Self {
        let mut out = Self::default();
        for (k, dp) in dps.iter().enumerate() {
            let position = b.push_vec3(dp, true);
            let normal = b.push_vec3(&normal_delta(k), false);
            out.push(
                json!({"POSITION": position, "NORMAL": normal}),
                frame_name(k),
                vec![(k, 1.0)],
            );
        }
        out
    }

    /// Full and in-between frames (see the module note).
    pub fn quantized(
        b: &mut GltfBuilder,
        q: &Quantizer,
        dps: &[Vec<Vec3>],
        normal_delta: &dyn Fn(usize) -> Vec<Vec3>,
    ) -> Self {
        let n = dps.len();
        let mut out = Self::default();
        // The last full frame (an odd frame's earlier neighbour), and the next frame's full form
        // when an odd frame had to compute it early as its later neighbour.
        let (mut prev, mut ahead): (Option<Full>, Option<Full>) = (None, None);
        // The targets that make up each full frame, for the in-between frames' half weights.
        let mut parts: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut halves = Vec::new();
        for k in 0..n {
            let frame = if k % 2 == 1 && k + 1 < n {
                let dn = normal_delta(k);
                let next = Full::new(q, &dps[k + 1], &normal_delta(k + 1));
                let mid = prev
                    .as_ref()
                    .and_then(|prev| between(q, prev, &next, &dps[k], &dn));
                ahead = Some(next);
                if let Some(mid) = mid {
                    out.push_between(b, k, mid, dps[k].len());
                    halves.push(k);
                    continue;
                }
                Full::new(q, &dps[k], &dn)
            } else {
                ahead
                    .take()
                    .unwrap_or_else(|| Full::new(q, &dps[k], &normal_delta(k)))
            };
            parts[k] = out.push_full(b, k, &frame);
            prev = Some(frame);
        }
        for k in halves {
            for &t in parts[k - 1].iter().chain(&parts[k + 1]) {
                out.keys[t].push((k, 0.5));
            }
        }
        out
    }

    /// STEP sampler output: every target's weight at each of `frames` keys, key-major.
    pub fn weights(&self, frames: usize) -> Vec<f32> {
        let t = self.targets.len();
        let mut w = vec![0.0f32; frames * t];
        for (j, keys) in self.keys.iter().enumerate() {
            for &(k, weight) in keys {
                w[k * t + j] = weight;
            }
        }
        w
    }

    fn push_full(&mut self, b: &mut GltfBuilder, k: usize, f: &Full) -> Vec<usize> {
        let name = frame_name(k);
        let position = b.push_snorm16(&f.position, true);
        let normal = b.push_snorm8(&f.normal, false);
        let mut ids = vec![self.push(
            json!({"POSITION": position, "NORMAL": normal}),
            name.clone(),
            vec![(k, 1.0)],
        )];
        if !f.rest.is_empty() {
            let zeros = self.zero_positions(b, f.position.len());
            let normal = b.push_sparse_snorm8(f.position.len(), &f.rest);
            ids.push(self.push(
                json!({"POSITION": zeros, "NORMAL": normal}),
                format!("{name}_normals"),
                vec![(k, 1.0)],
            ));
        }
        ids
    }

    fn push_between(&mut self, b: &mut GltfBuilder, k: usize, m: Between, count: usize) {
        let name = frame_name(k);
        if let Some((residual, weight)) = m.residual {
            let position = b.push_snorm8(&residual, true);
            let zeros = self.zero_normals(b, count);
            self.push(
                json!({"POSITION": position, "NORMAL": zeros}),
                format!("{name}_residual"),
                vec![(k, weight)],
            );
        }
        if !m.normal_fix.is_empty() {
            let zeros = self.zero_positions(b, count);
            let normal = b.push_sparse_snorm8(count, &m.normal_fix);
            self.push(
                json!({"POSITION": zeros, "NORMAL": normal}),
                format!("{name}_normals"),
                vec![(k, 1.0)],
            );
        }
    }

    // three.js takes a target's missing POSITION or NORMAL as the base mesh's, so targets that
    // leave one unchanged point at zeros, stored once (an accessor without a buffer view is zeros
    // by the spec, but glTF readers built on the gltf crate refuse it).
    fn zero_positions(&mut self, b: &mut GltfBuilder, count: usize) -> usize {
        *self
            .zero_positions
            .get_or_insert_with(|| b.push_snorm16(&vec![[0i16; 3]; count], true))
    }

    fn zero_normals(&mut self, b: &mut GltfBuilder, count: usize) -> usize {
        *self
            .zero_normals
            .get_or_insert_with(|| b.push_snorm8(&vec![[0i8; 3]; count], false))
    }

    fn push(&mut self, target: Value, name: String, keys: Vec<(usize, f32)>) -> usize {
        self.targets.push(target);
        self.names.push(name);
        self.keys.push(keys);
        self.targets.len() - 1
    }
}

fn frame_name(k: usize) -> String {
    format!("frame_{k:05}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quantizer with node scale `scale` (the offset does not matter to displacements).
    fn quantizer(scale: f32) -> Quantizer {
        Quantizer::fit(&[Vec3::splat(-scale), Vec3::splat(scale)], &[])
    }

    /// Deterministic values in [-1, 1].
    fn noise(seed: u32, n: usize) -> Vec<Vec3> {
        let mut s = seed.wrapping_mul(2_654_435_761).max(1);
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s as f32 / u32::MAX as f32) * 2.0 - 1.0
        };
        (0..n).map(|_| Vec3::new(next(), next(), next())).collect()
    }

    #[test]
    fn an_in_between_frame_reads_back_as_precisely_as_a_full_one() {
        let q = quantizer(1.0);
        let n = 500;
        // Neighbours with large moves and normal deltas beyond int8's [-1, 1]; the middle frame
        // their mean plus a few millimetres and a small turn of the normals.
        let (dp0, dp2) = (noise(1, n), noise(2, n));
        let (dn0, dn2): (Vec<Vec3>, Vec<Vec3>) = (
            noise(3, n).iter().map(|v| *v * 1.9).collect(),
            noise(4, n).iter().map(|v| *v * 1.9).collect(),
        );
        let wobble = noise(5, n);
        let dp1: Vec<Vec3> = (0..n)
            .map(|v| (dp0[v] + dp2[v]) * 0.5 + wobble[v] * 0.003)
            .collect();
        let dn1: Vec<Vec3> = (0..n)
            .map(|v| (dn0[v] + dn2[v]) * 0.5 + wobble[v] * 0.02)
            .collect();
        let (prev, next) = (Full::new(&q, &dp0, &dn0), Full::new(&q, &dp2, &dn2));
        let m = between(&q, &prev, &next, &dp1, &dn1).expect("a 3 mm residual qualifies");
        let (residual, weight) = m.residual.expect("the mean is not exact");
        let step16 = q.scale / 32767.0;
        for v in 0..n {
            let p = (prev.dp[v] + next.dp[v]) * 0.5 + from_snorm8(residual[v]) * weight * q.scale;
            let err = (p - dp1[v]).abs().max_element();
            assert!(err <= 0.5 * step16 + 1e-6, "vertex {v}: {err} m off");
            let mut nd = (prev.dn[v] + next.dn[v]) * 0.5;
            if let Some((_, c)) = m.normal_fix.iter().find(|(i, _)| *i as usize == v) {
                nd += from_snorm8(*c);
            }
            let err = (nd - dn1[v]).abs().max_element();
            assert!(err <= 0.5 / 127.0 + 1e-6, "vertex {v}: normal {err} off");
        }
        // Full frames keep the same bounds (their normals through the sparse remainder).
        for (f, (dp, dn)) in [(&prev, (&dp0, &dn0)), (&next, (&dp2, &dn2))] {
            for (got, want) in f.dp.iter().zip(dp.iter()) {
                assert!((*got - *want).abs().max_element() <= 0.5 * step16 + 1e-6);
            }
            for (got, want) in f.dn.iter().zip(dn.iter()) {
                assert!((*got - *want).abs().max_element() <= 0.5 / 127.0 + 1e-6);
            }
        }
    }

    #[test]
    fn a_residual_beyond_127_int16_steps_or_a_normal_beyond_int8_keeps_the_frame_full() {
        let q = quantizer(1.0);
        let n = 50;
        let zeros = vec![Vec3::ZERO; n];
        let full = Full::new(&q, &zeros, &zeros);
        let step16 = q.scale / 32767.0;
        let moved = |d: f32| -> Vec<Vec3> {
            (0..n)
                .map(|v| Vec3::X * d * (v as f32 / n as f32))
                .collect()
        };
        let largest = |d: f32| d * (n - 1) as f32 / n as f32;
        // Just within: qualifies; just beyond: does not.
        let inside = 126.0 * step16 / largest(1.0);
        assert!(between(&q, &full, &full, &moved(inside), &zeros).is_some());
        let outside = 128.5 * step16 / largest(1.0);
        assert!(between(&q, &full, &full, &moved(outside), &zeros).is_none());
        let turned: Vec<Vec3> = (0..n).map(|_| Vec3::new(0.0, -1.5, 0.0)).collect();
        assert!(between(&q, &full, &full, &zeros, &turned).is_none());
        let nan: Vec<Vec3> = (0..n).map(|_| Vec3::NAN).collect();
        assert!(between(&q, &full, &full, &nan, &zeros).is_none());
    }
}
