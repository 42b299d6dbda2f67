//! The dispatch plan of the correspondence network (`corr-v1`) for one input shape: `batch` meshes of
//! `verts` vertices each, one column space split into chunks as NPT's are. Six convolutions through
//! the matmul kernel, InstanceNorm + ReLU fused into each one's prologue from the statistics pass
//! after the one before:
//!
//! `conv1 -> stats -> conv2 -> stats -> conv4 -> stats -> conv6 -> stats -> conv7 -> stats -> conv8`
//!
//! `conv3`, `conv5` and the pooled vectors are not run: the pooled vectors reach `conv4`/`conv6` as a
//! per-channel constant, which the InstanceNorm after them cancels (see `npt_core::corr`), so
//! `conv4` and `conv6` are uploaded with their per-vertex input columns only.

use super::builder::Builder;
use super::chunking::{self, Chunking, Limits};
use super::ops::{Load, Matmul};
use super::{Dispatch, Slot, COPY_DST};
use crate::context::GpuContext;
use crate::kernels::Kernels;
use crate::upload::GpuConv;

/// The convolutions that run: conv1, conv2, conv4 and conv6 (per-vertex columns), conv7, conv8.
pub struct GpuCorrNetwork {
    pub convs: [GpuConv; 6],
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
    // Activations ping-pong between two slots: `a` holds conv1, conv4 and conv7, `b` conv2 and conv6.
    let a_width = c[0].out.max(c[2].out).max(c[4].out);
    let b_width = c[1].out.max(c[3].out);
    let space = chunking::space(batch, verts, a_width.max(b_width).max(3), limits);
    let mut b = Builder::new(&ctx.device, kernels, batch, &space, &space);
    let input = b.slot("corr xyz", &space, 3, COPY_DST);
    let slots = [
        b.slot("corr a", &space, a_width, COPY_DST),
        b.slot("corr b", &space, b_width, COPY_DST),
    ];
    let out = b.slot("corr output", &space, 3, wgpu::BufferUsages::COPY_SRC);
    b.matmul(&space, Matmul::new(&c[0], &input, &slots[0]));
    for k in 1..6 {
        let x = &slots[(k + 1) % 2];
        let y = if k == 5 { &out } else { &slots[k % 2] };
        let stats = b.stats(&space, x, c[k - 1].out);
        b.matmul(
            &space,
            Matmul::new(&c[k], x, y).load(Load::NormRelu { stats: &stats }),
        );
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
        dispatches,
    }
}
