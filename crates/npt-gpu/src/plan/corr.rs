//! The dispatch plan of the correspondence network (`corr-v1`, `corr-v2`) for one input shape:
//! `batch` meshes of `verts` vertices each, one column space split into chunks as NPT's are. Every
//! convolution goes through the matmul kernel, InstanceNorm + ReLU fused into its prologue from the
//! statistics pass after the one before it. Activations ping-pong between two slots, `a` and `b`.
//!
//! corr-v1, six convolutions:
//!
//! `conv1 -> stats -> conv2 -> stats -> conv4 -> stats -> conv6 -> stats -> conv7 -> stats -> conv8`
//!
//! `conv3`, `conv5` and the pooled vectors are not run: the pooled vectors reach `conv4`/`conv6` as a
//! per-channel constant, which the InstanceNorm after them cancels (see `npt_core::corr`), so
//! `conv4` and `conv6` are uploaded with their per-vertex input columns only.
//!
//! corr-v2 adds, before `conv4` (likewise `conv6` with `conv5`, `g2` and `global6`):
//!
//! `conv3 (of relu(IN f2)) -> stats -> maxpool -> g1`, then after conv4's statistics
//! `pooled_bias(global4, g1)`, which folds the per-mesh bias `global4 g1` after conv4's norm into
//! the norm's mean, so the matmuls that read `f4` keep their `NormRelu` prologue. The pooled codes
//! are `[batch, channels]`, one per mesh, zeroed before every run (the max-pool's atomic max).
//! `conv3`'s output lives in slot `a` (dead `f1`) and `conv5`'s in `b` (dead `f2`) until pooled, so
//! corr-v2 needs no third slot, only wider ones.

use super::builder::Builder;
use super::chunking::{self, Chunking, Limits};
use super::ops::{Load, Matmul};
use super::types::{Dispatch, Slot, COPY_DST};
use crate::context::GpuContext;
use crate::kernels::Kernels;
use crate::upload::GpuConv;

/// One pooled code of corr-v2: `conv` makes the feature that is max-pooled (conv3, conv5), `global`
/// turns the code into the bias after the next layer's norm (global4, global6).
pub struct GpuPooledBias {
    pub conv: GpuConv,
    pub global: GpuConv,
}

/// The convolutions that run: conv1, conv2, conv4 and conv6 (per-vertex columns), conv7, conv8;
/// and in corr-v2 the two pooled codes' convolutions.
pub struct GpuCorrNetwork {
    pub convs: [GpuConv; 6],
    pub pooled: Option<[GpuPooledBias; 2]>,
}

impl GpuCorrNetwork {
    /// Channels of slots `a` and `b`: `a` holds conv1, conv4 and conv7 (corr-v2: and conv3), `b`
    /// conv2 and conv6 (corr-v2: and conv5).
    pub fn slot_widths(&self) -> [usize; 2] {
        let c = &self.convs;
        let (a3, b5) = self
            .pooled
            .as_ref()
            .map_or((0, 0), |[g1, g2]| (g1.conv.out, g2.conv.out));
        [
            c[0].out.max(c[2].out).max(c[4].out).max(a3),
            c[1].out.max(c[3].out).max(b5),
        ]
    }
}

pub struct CorrPlan {
    pub batch: usize,
    pub verts: usize,
    pub space: Chunking,
    /// Mesh xyz per chunk, `[3, cols]`, uploaded before every run.
    pub input: Slot,
    /// Canonical coordinates per chunk, `[3, cols]`.
    pub out: Slot,
    pub staging: wgpu::Buffer,
    /// Zeroed before every run: corr-v2's pooled codes (max-pool accumulators).
    pub clears: Vec<wgpu::Buffer>,
    pub dispatches: Vec<Dispatch>,
}

/// Records every dispatch of one forward pass of `batch` meshes of `verts` vertices.
pub fn build(
    ctx: &GpuContext,
    kernels: &Kernels,
    net: &GpuCorrNetwork,
    batch: usize,
    verts: usize,
    limits: Limits,
) -> CorrPlan {
    let c = &net.convs;
    let [a_width, b_width] = net.slot_widths();
    let space = chunking::space(batch, verts, a_width.max(b_width).max(3), limits);
    let mut b = Builder::new(&ctx.device, kernels, batch, &space, &space);
    let input = b.slot("corr xyz", &space, 3, COPY_DST);
    let slots = [
        b.slot("corr a", &space, a_width, COPY_DST),
        b.slot("corr b", &space, b_width, COPY_DST),
    ];
    let out = b.slot("corr output", &space, 3, wgpu::BufferUsages::COPY_SRC);
    let mut clears = Vec::new();
    b.matmul(&space, Matmul::new(&c[0], &input, &slots[0]));
    let mut stats = b.stats(&space, &slots[0], c[0].out);
    for k in 1..6 {
        // conv_k reads slot (k + 1) % 2 and writes the other (or the output).
        let x = &slots[(k + 1) % 2];
        let y = if k == 5 { &out } else { &slots[k % 2] };
        // corr-v2, before conv4 (k = 2) and conv6 (k = 3): the pooled code of the same input, made
        // in `y` (free until this convolution writes it).
        let pooled = match (&net.pooled, k) {
            (Some(p), 2 | 3) => Some(&p[k - 2]),
            _ => None,
        };
        let code = pooled.map(|p| {
            let w = p.conv.out;
            let m = Matmul::new(&p.conv, x, y).load(Load::NormRelu { stats: &stats });
            b.matmul(&space, m);
            let feature_stats = b.stats(&space, y, w);
            let code = b.buffer("corr pooled code", batch * w, COPY_DST);
            b.maxpool(&space, y, &feature_stats, w, &code);
            code
        });
        b.matmul(
            &space,
            Matmul::new(&c[k], x, y).load(Load::NormRelu { stats: &stats }),
        );
        if k < 5 {
            stats = b.stats(&space, y, c[k].out);
        }
        if let (Some(p), Some(code)) = (pooled, code) {
            b.pooled_bias(&p.global, &code, &stats);
            clears.push(code);
        }
    }
    let dispatches = b.finish(ctx.limits.min_uniform_buffer_offset_alignment);
    CorrPlan {
        batch,
        verts,
        space,
        input,
        out,
        staging: ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("corr readback"),
            size: (space.total * 3 * 4) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }),
        clears,
        dispatches,
    }
}

#[cfg(test)]
mod tests {
    use super::super::chunking;
    use super::*;
    use crate::engine::{read_buffer, submit_dispatches};
    use crate::upload::conv;
    use npt_core::network::Conv;
    use npt_mesh::random::SplitMix64;

    /// `pooled_bias.wgsl` against the same fold in f64 on the CPU, at sizes that fill no workgroup
    /// evenly: 3 meshes, a 67-channel code into 70 channels (210 threads in 64-wide groups).
    #[test]
    fn pooled_bias_matches_cpu_at_awkward_sizes() {
        let ctx = match GpuContext::new(None) {
            Ok(c) => c,
            Err(e) => panic!("GPU tests need an adapter: {e}"),
        };
        let (meshes, inp, out) = (3, 67, 70);
        let mut rng = SplitMix64::new(3);
        let mut draw = |n: usize, f: &dyn Fn(f64) -> f64| -> Vec<f32> {
            (0..n).map(|_| f(rng.normal()) as f32).collect()
        };
        let global = Conv {
            inp,
            out,
            weight: draw(inp * out, &|x| x / (inp as f64).sqrt()),
            bias: draw(out, &|x| 0.1 * x),
        };
        let pooled = draw(meshes * inp, &|x| x.abs());
        // (mean, 1/std) pairs, 1/std spread over two orders of magnitude.
        let stats: Vec<f32> = draw(meshes * out * 2, &|x| x)
            .chunks_exact(2)
            .flat_map(|s| [s[0], (f64::from(s[1]) * 2.3).exp() as f32])
            .collect();

        let kernels = Kernels::new(&ctx.device, false);
        let limits = Limits {
            max_binding_bytes: 1 << 20,
            max_groups: 1 << 16,
        };
        let space = chunking::space(meshes, 4, 4, limits);
        let mut b = Builder::new(&ctx.device, &kernels, meshes, &space, &space);
        let copy = wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC;
        let pooled_buf = b.buffer("pooled", pooled.len(), copy);
        let stats_buf = b.buffer("stats", stats.len(), copy);
        ctx.queue
            .write_buffer(&pooled_buf, 0, bytemuck::cast_slice(&pooled));
        ctx.queue
            .write_buffer(&stats_buf, 0, bytemuck::cast_slice(&stats));
        let g = conv(&ctx.device, &global, false);
        b.pooled_bias(&g, &pooled_buf, &stats_buf);
        let dispatches = b.finish(ctx.limits.min_uniform_buffer_offset_alignment);
        let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: stats_buf.size(),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let got: Vec<f32> = ctx
            .checked(|| submit_dispatches(&ctx, &[], &dispatches, &[stats_buf], &staging))
            .and_then(|()| read_buffer(&ctx.device, &staging))
            .expect("pooled_bias runs");

        for m in 0..meshes {
            for o in 0..out {
                let code = &pooled[m * inp..(m + 1) * inp];
                let row = &global.weight[o * inp..(o + 1) * inp];
                let terms = row
                    .iter()
                    .zip(code)
                    .map(|(&w, &c)| f64::from(w) * f64::from(c));
                let beta = f64::from(global.bias[o]) + terms.clone().sum::<f64>();
                let i = m * out + o;
                let (mean, rstd) = (f64::from(stats[2 * i]), f64::from(stats[2 * i + 1]));
                let want = mean - beta / rstd;
                // f32 rounding of a 67-term dot product, divided by rstd.
                let scale = mean.abs()
                    + (global.bias[o].abs() as f64 + terms.map(f64::abs).sum::<f64>()) / rstd;
                let err = (f64::from(got[2 * i]) - want).abs();
                assert!(
                    err <= 1e-5 * scale.max(1e-3),
                    "mesh {m} channel {o}: {} vs {want}",
                    got[2 * i]
                );
                assert_eq!(got[2 * i + 1], stats[2 * i + 1], "1/std is kept");
            }
        }
    }
}
