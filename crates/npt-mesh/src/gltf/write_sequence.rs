//! An animation written as one glTF: the base mesh with one morph target per frame (or the
//! quantized targets `morph.rs` encodes) and a STEP animation of the weights.

use super::morph::FrameTargets;
use super::write::{
    merge_surface, mesh_primitives, result_node, Compression, GltfBuilder, Quantizer,
};
use crate::Mesh;
use glam::Vec3;
use serde_json::json;

/// Frames and times that make an animation of `base`.
fn check_sequence(base: &Mesh, frames: &[Vec<Vec3>], times: &[f32]) -> Result<(), String> {
    if frames.is_empty() || frames.len() != times.len() {
        return Err(format!(
            "{} frames with {} times",
            frames.len(),
            times.len()
        ));
    }
    if let Some((k, f)) = frames
        .iter()
        .enumerate()
        .find(|(_, f)| f.len() != base.positions.len())
    {
        return Err(format!(
            "frame {k} has {} vertices, the mesh {}",
            f.len(),
            base.positions.len()
        ));
    }
    if times.windows(2).any(|w| w[1] <= w[0]) {
        return Err("frame times must increase".into());
    }
    Ok(())
}

/// `base` with morph targets for the frames (positions, and normals recomputed per frame; one
/// float target per frame, or quantized as `morph.rs` describes) and an animation named `name`
/// whose STEP sampler sets, at `times[k]`, the weights that make frame k: the file plays the
/// sequence in Blender, three.js and other glTF viewers.
pub fn sequence_to_gltf_bytes(
    base: &Mesh,
    frames: &[Vec<Vec3>],
    times: &[f32],
    name: &str,
    binary: bool,
    compress: Compression,
) -> Result<Vec<u8>, String> {
    check_sequence(base, frames, times)?;
    let mut b = GltfBuilder::new();
    let mut displacements: Vec<Vec<Vec3>> = frames
        .iter()
        .map(|f| {
            f.iter()
                .zip(&base.positions)
                .map(|(p, q)| *p - *q)
                .collect()
        })
        .collect();
    let quant = (compress == Compression::Quantize).then(|| {
        let mut q = Quantizer::fit(&base.positions, &displacements);
        // Room for the displacements from the quantized base (below), which differ by up to
        // half a step.
        q.scale *= 1.0 + 1.0 / 32767.0;
        q
    });
    if let Some(q) = &quant {
        // Displacements from the base as a reader gets it back, so that a frame's position is as
        // precise as its displacement (half a step), not that plus the base's own rounding.
        let back: Vec<Vec3> = base
            .positions
            .iter()
            .map(|p| q.position_of(q.position(*p)))
            .collect();
        for (d, f) in displacements.iter_mut().zip(frames) {
            for ((d, p), b) in d.iter_mut().zip(f).zip(&back) {
                *d = *p - *b;
            }
        }
    }
    let base_normals = base
        .normals
        .clone()
        .unwrap_or_else(|| base.compute_normals());
    let normal_delta = |k: usize| -> Vec<Vec3> {
        base.with_positions(frames[k].clone())
            .compute_normals()
            .iter()
            .zip(&base_normals)
            .map(|(n, m)| *n - *m)
            .collect()
    };
    let targets = match &quant {
        Some(q) => FrameTargets::quantized(&mut b, q, &displacements, &normal_delta),
        None => FrameTargets::float(&mut b, &displacements, &normal_delta),
    };
    let weights = targets.weights(frames.len());
    let t = targets.targets.len();
    let FrameTargets {
        targets,
        names: target_names,
        ..
    } = targets;
    let input = b.push_f32(times, "SCALAR", None, true);
    let output = b.push_f32(&weights, "SCALAR", None, false);
    let (prims, doc) = mesh_primitives(&mut b, base, Some(&targets), quant.as_ref());
    let mut root = json!({
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "meshes": [{
            "name": "npt_result", "primitives": prims, "weights": vec![0.0f32; t],
            "extras": {"targetNames": target_names},
        }],
        "animations": [{
            "name": name,
            "samplers": [{"input": input, "output": output, "interpolation": "STEP"}],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
        }],
    });
    result_node(&mut root, quant.as_ref());
    merge_surface(&mut root, doc);
    Ok(b.finish(root, binary))
}
