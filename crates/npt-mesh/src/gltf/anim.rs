//! Animations: channels sampled at any time (STEP, LINEAR with slerp, CUBICSPLINE), and a mesh posed
//! by them frame after frame — a skinned, animated glTF becomes a sequence of pose meshes.

use super::read::{Instance, RawMesh};
use super::scene::{SceneGraph, Trs};
use super::Source;
use crate::sequence::{PoseSequence, SequenceOptions};
use crate::MeshError;
use crate::UpAxis;
use glam::{Quat, Vec3, Vec4};
use gltf::animation::{Interpolation, Property};
use std::path::Path;

/// The most frames one sequence may have (guards against `--fps 1e9`).
pub const MAX_FRAMES: usize = 100_000;
/// The most frames x vertices one sequence may hold (12 bytes each: 3 GB).
pub const MAX_FRAME_VERTICES: usize = 250_000_000;

/// What `npt info` and the viewer show about a file's animations.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimationInfo {
    pub index: usize,
    pub name: Option<String>,
    pub start: f32,
    pub end: f32,
    pub channels: usize,
}

struct Channel {
    node: usize,
    property: Property,
    interpolation: Interpolation,
    times: Vec<f32>,
    /// `width` floats per key (3 per key for CUBICSPLINE: in-tangent, value, out-tangent).
    values: Vec<f32>,
    width: usize,
}

struct Clip {
    name: Option<String>,
    channels: Vec<Channel>,
    start: f32,
    end: f32,
}

impl Clip {
    fn read(src: &Source, anim: &gltf::Animation) -> Result<Self, MeshError> {
        let mut channels = Vec::new();
        for ch in anim.channels() {
            super::accessors::check_channel(src, &ch)?;
            let reader = ch.reader(|b| src.buffer(b));
            let times: Vec<f32> = reader
                .read_inputs()
                .ok_or_else(|| src.invalid("animation channel has no input times"))?
                .collect();
            let interpolation = ch.sampler().interpolation();
            let per_key = if interpolation == Interpolation::CubicSpline {
                3
            } else {
                1
            };
            let (values, width): (Vec<f32>, usize) = match reader.read_outputs() {
                Some(gltf::animation::util::ReadOutputs::Translations(it)) => {
                    (it.flatten().collect(), 3)
                }
                Some(gltf::animation::util::ReadOutputs::Scales(it)) => (it.flatten().collect(), 3),
                Some(gltf::animation::util::ReadOutputs::Rotations(r)) => {
                    (r.into_f32().flatten().collect(), 4)
                }
                Some(gltf::animation::util::ReadOutputs::MorphTargetWeights(w)) => {
                    // One weight per morph target of the node's mesh, per key.
                    let v: Vec<f32> = w.into_f32().collect();
                    let width = v.len() / (times.len() * per_key).max(1);
                    (v, width.max(1))
                }
                None => return Err(src.invalid("animation channel has no output values")),
            };
            let interpolation = ch.sampler().interpolation();
            let per_key = if interpolation == Interpolation::CubicSpline {
                3
            } else {
                1
            };
            if times.is_empty() || values.len() < times.len() * width * per_key {
                return Err(src.invalid(format!(
                    "animation channel {} has {} keys but {} values",
                    ch.index(),
                    times.len(),
                    values.len()
                )));
            }
            if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] < w[0]) {
                return Err(src.invalid(format!(
                    "animation channel {} has key times that are not finite and increasing",
                    ch.index()
                )));
            }
            channels.push(Channel {
                node: ch.target().node().index(),
                property: ch.target().property(),
                interpolation,
                times,
                values,
                width,
            });
        }
        let start = channels
            .iter()
            .map(|c| c.times[0])
            .fold(f32::INFINITY, f32::min);
        let end = channels
            .iter()
            .map(|c| c.times[c.times.len() - 1])
            .fold(f32::NEG_INFINITY, f32::max);
        let (start, end) = if channels.is_empty() {
            (0.0, 0.0)
        } else {
            (start, end)
        };
        Ok(Self {
            name: anim.name().map(str::to_owned),
            channels,
            start,
            end,
        })
    }

    /// Applies every channel at time `t` to the local transforms and morph weights.
    fn apply(&self, t: f32, locals: &mut [Trs], morph: &mut [Vec<f32>]) {
        for c in &self.channels {
            let v = c.sample(t);
            let Some(local) = locals.get_mut(c.node) else {
                continue;
            };
            match c.property {
                Property::Translation => {
                    local.t = Vec3::new(v[0], v[1], v[2]);
                    local.matrix = None;
                }
                Property::Scale => {
                    local.s = Vec3::new(v[0], v[1], v[2]);
                    local.matrix = None;
                }
                Property::Rotation => {
                    local.r = Quat::from_xyzw(v[0], v[1], v[2], v[3]).normalize();
                    local.matrix = None;
                }
                Property::MorphTargetWeights => {
                    if let Some(w) = morph.get_mut(c.node) {
                        *w = v;
                    }
                }
            }
        }
    }
}

impl Channel {
    fn key(&self, k: usize, part: usize) -> &[f32] {
        let per_key = if self.interpolation == Interpolation::CubicSpline {
            3
        } else {
            1
        };
        let at = (k * per_key + part) * self.width;
        &self.values[at..at + self.width]
    }

    fn sample(&self, t: f32) -> Vec<f32> {
        let n = self.times.len();
        let value = if self.interpolation == Interpolation::CubicSpline {
            1
        } else {
            0
        };
        if t <= self.times[0] || n == 1 {
            return self.key(0, value).to_vec();
        }
        if t >= self.times[n - 1] {
            return self.key(n - 1, value).to_vec();
        }
        // Last key at or before t.
        let k = self.times.partition_point(|&x| x <= t) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let dt = t1 - t0;
        let u = if dt > 0.0 { (t - t0) / dt } else { 0.0 };
        match self.interpolation {
            Interpolation::Step => self.key(k, 0).to_vec(),
            Interpolation::Linear => {
                let (a, b) = (self.key(k, 0), self.key(k + 1, 0));
                if self.property == Property::Rotation {
                    let qa = Quat::from_vec4(Vec4::from_slice(a)).normalize();
                    let qb = Quat::from_vec4(Vec4::from_slice(b)).normalize();
                    qa.slerp(qb, u).to_array().to_vec()
                } else {
                    a.iter().zip(b).map(|(x, y)| x + (y - x) * u).collect()
                }
            }
            Interpolation::CubicSpline => {
                // Hermite basis with tangents scaled by the key interval (glTF spec, Appendix C).
                let (p0, m0) = (self.key(k, 1), self.key(k, 2));
                let (p1, m1) = (self.key(k + 1, 1), self.key(k + 1, 0));
                let (u2, u3) = (u * u, u * u * u);
                let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
                let h10 = u3 - 2.0 * u2 + u;
                let h01 = -2.0 * u3 + 3.0 * u2;
                let h11 = u3 - u2;
                let mut out: Vec<f32> = (0..self.width)
                    .map(|i| h00 * p0[i] + h10 * dt * m0[i] + h01 * p1[i] + h11 * dt * m1[i])
                    .collect();
                if self.property == Property::Rotation {
                    let q = Quat::from_vec4(Vec4::from_slice(&out)).normalize();
                    out = q.to_array().to_vec();
                }
                out
            }
        }
    }
}

/// Every animation in the file with its time range.
pub fn list_animations(path: &Path) -> Result<Vec<AnimationInfo>, MeshError> {
    let src = Source::read(path)?;
    src.doc
        .animations()
        .map(|a| {
            let clip = Clip::read(&src, &a)?;
            Ok(AnimationInfo {
                index: a.index(),
                name: clip.name.clone(),
                start: clip.start,
                end: clip.end,
                channels: clip.channels.len(),
            })
        })
        .collect()
}

/// A glTF pose source, parsed once: its animation sampled when it has one (or one was asked for),
/// else its static mesh as a single frame.
pub fn load_gltf_pose_source(
    path: &Path,
    opts: &SequenceOptions,
) -> Result<PoseSequence, MeshError> {
    let src = Source::read(path)?;
    if src.doc.animations().len() > 0 || opts.animation.is_some() {
        return sample(&src, opts);
    }
    let mesh = super::read::static_mesh(&src, opts.mesh.as_deref())?;
    Ok(crate::sequence::single(mesh, UpAxis::Y))
}

/// Samples an animation of a glTF file into one posed mesh per frame (CPU skinning with the file's
/// skin, node animation and morph weights all applied), in scene coordinates.
pub fn load_gltf_sequence(path: &Path, opts: &SequenceOptions) -> Result<PoseSequence, MeshError> {
    sample(&Source::read(path)?, opts)
}

/// [`load_gltf_sequence`] on bytes already read; external buffers are resolved next to `path`.
pub fn parse_gltf_sequence(
    bytes: &[u8],
    path: &Path,
    opts: &SequenceOptions,
) -> Result<PoseSequence, MeshError> {
    sample(&Source::parse(bytes, path)?, opts)
}

fn sample(src: &Source, opts: &SequenceOptions) -> Result<PoseSequence, MeshError> {
    let graph = SceneGraph::new(src)?;
    let inst = Instance::select(src, &graph, opts.mesh.as_deref())?;
    let raw = RawMesh::read(src, inst.mesh)?;
    let anim = match &opts.animation {
        Some(sel) => {
            let by_index = sel.parse::<usize>().ok();
            src.doc
                .animations()
                .find(|a| Some(a.index()) == by_index || a.name() == Some(sel.as_str()))
                .ok_or_else(|| {
                    let names: Vec<String> = src
                        .doc
                        .animations()
                        .map(|a| format!("{} ({})", a.index(), a.name().unwrap_or("unnamed")))
                        .collect();
                    src.invalid(format!(
                        "no animation {sel:?}; available: {}",
                        if names.is_empty() {
                            "none".into()
                        } else {
                            names.join(", ")
                        }
                    ))
                })?
        }
        None => src
            .doc
            .animations()
            .next()
            .ok_or_else(|| src.invalid("file has no animation"))?,
    };
    let clip = Clip::read(src, &anim)?;
    let fps = opts.fps.unwrap_or(30.0);
    if !(fps.is_finite() && fps > 0.0) {
        return Err(src.invalid(format!("frame rate {fps} must be a positive number")));
    }
    let start = opts.start.unwrap_or(clip.start);
    let end = opts.end.unwrap_or(clip.end);
    if !(start.is_finite() && end.is_finite() && end >= start) {
        return Err(src.invalid(format!(
            "time range {start}..{end} s is empty or not finite"
        )));
    }
    // A small epsilon keeps the last key frame when (end - start) * fps is an integer in theory.
    let count = ((end - start) * fps + 1e-3).floor() as f64 + 1.0;
    if count > MAX_FRAMES as f64 {
        return Err(src.invalid(format!(
            "{count} frames ({start}..{end} s at {fps} fps) is more than {MAX_FRAMES}"
        )));
    }
    let count = count as usize;
    // All frames are held in memory: keep them to a few GB.
    if count.saturating_mul(raw.positions.len()) > MAX_FRAME_VERTICES {
        return Err(src.invalid(format!(
            "{count} frames of {} vertices is too much to hold at once; lower --fps or narrow \
             --start/--end",
            raw.positions.len()
        )));
    }
    let mut frames = Vec::with_capacity(count);
    let mut times = Vec::with_capacity(count);
    let node_count = src.doc.nodes().len();
    for f in 0..count {
        let t = start + f as f32 / fps;
        let mut locals = graph.rest.clone();
        let mut morph: Vec<Vec<f32>> = vec![Vec::new(); node_count];
        clip.apply(t, &mut locals, &mut morph);
        let world = graph.world(&locals);
        let weights = inst
            .node
            .and_then(|n| morph.get(n))
            .filter(|w| !w.is_empty())
            .map(Vec::as_slice)
            .or(raw.default_weights.as_deref());
        let mesh = raw.pose(src, &inst, &world, weights)?;
        crate::validate_points(&mesh.positions)
            .map_err(|e| src.invalid(format!("frame {f} (t = {t} s): {e}")))?;
        frames.push(mesh.positions);
        times.push(t - start);
    }
    Ok(PoseSequence {
        name: clip.name.clone(),
        frames,
        times,
        fps,
        triangles: raw.triangles.clone(),
        up: UpAxis::Y,
    })
}
