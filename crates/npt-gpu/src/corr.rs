//! The correspondence network (`corr-v1`, `corr-v2`) on the GPU: weights uploaded once, a cached
//! dispatch plan per (batch, vertex count), meshes of one vertex count run as one batch (each with
//! its own statistics and, in corr-v2, its own pooled codes). The passes are in `plan/corr.rs`.

use crate::context::GpuContext;
use crate::engine::{
    limits, read_buffer, submit_dispatches, unpack_columns, upload_columns, use_rows, EngineOptions,
};
use crate::error::GpuError;
use crate::kernels::Kernels;
use crate::plan::corr::{self, CorrPlan, GpuCorrNetwork, GpuPooledBias};
use crate::upload::conv;
use glam::Vec3;
use npt_core::corr::{check_meshes, CorrBackend, CorrNetwork};
use npt_core::network::Conv;
use npt_core::BackendError;

pub struct GpuCorrEngine {
    ctx: GpuContext,
    kernels: Kernels,
    net: GpuCorrNetwork,
    opts: EngineOptions,
    plan: Option<CorrPlan>,
}

/// The first `inp` input columns of `c` (the per-vertex part of `conv4`/`conv6`), with its bias.
fn leading_columns(c: &Conv, inp: usize) -> Conv {
    Conv {
        inp,
        out: c.out,
        weight: c
            .weight
            .chunks_exact(c.inp)
            .flat_map(|row| &row[..inp])
            .copied()
            .collect(),
        bias: c.bias.clone(),
    }
}

impl GpuCorrEngine {
    /// Uploads the convolutions that can change the output (see `plan/corr.rs`): in corr-v2 also
    /// conv3, conv5 and the global convolutions; `opts`'s resampling seed is not used.
    pub fn new(
        ctx: GpuContext,
        network: &CorrNetwork,
        opts: EngineOptions,
    ) -> Result<Self, GpuError> {
        network.check().map_err(GpuError::Network)?;
        let [_, w2, _, w4, ..] = network.config.widths;
        let c = &network.convs;
        let d = &ctx.device;
        let rows = use_rows(&ctx, &opts);
        let net = GpuCorrNetwork {
            convs: [
                conv(d, &c[0], rows),
                conv(d, &c[1], rows),
                conv(d, &leading_columns(&c[3], w2), rows),
                conv(d, &leading_columns(&c[5], w4), rows),
                conv(d, &c[6], rows),
                conv(d, &c[7], rows),
            ],
            pooled: network.globals.as_ref().map(|[g4, g6]| {
                [(&c[2], g4), (&c[4], g6)].map(|(feature, global)| GpuPooledBias {
                    conv: conv(d, feature, rows),
                    // Folded by pooled_bias.wgsl, never a matmul.
                    global: conv(d, global, false),
                })
            }),
        };
        Ok(Self {
            kernels: Kernels::new(&ctx.device, rows),
            ctx,
            net,
            opts,
            plan: None,
        })
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Number of vertex chunks the last plan used.
    pub fn last_chunks(&self) -> Option<usize> {
        self.plan.as_ref().map(|p| p.space.count)
    }

    /// How many meshes of `verts` vertices run as one GPU batch.
    pub fn batch_capacity(&self, verts: usize) -> usize {
        // Input, the two activation slots and the output, per vertex.
        let [a, b] = self.net.slot_widths();
        let floats = 3 + a + b + 3;
        let per_mesh = (floats * verts * 4) as u64;
        (self.opts.memory_budget_bytes / per_mesh.max(1)).max(1) as usize
    }

    fn ensure_plan(&mut self, batch: usize, verts: usize) -> Result<(), GpuError> {
        if self
            .plan
            .as_ref()
            .is_some_and(|p| p.batch == batch && p.verts == verts)
        {
            return Ok(());
        }
        let cols = batch * verts;
        if cols > u32::MAX as usize / 4 {
            return Err(GpuError::TooLarge(format!(
                "{cols} vertices in one batch exceed what 32-bit indices address"
            )));
        }
        self.plan = None; // free the old buffers first
        let limits = limits(&self.ctx, &self.opts);
        let plan = self
            .ctx
            .checked(|| corr::build(&self.ctx, &self.kernels, &self.net, batch, verts, limits))?;
        self.plan = Some(plan);
        Ok(())
    }

    /// One batch of meshes of one vertex count.
    fn run_batch(&mut self, meshes: &[&[Vec3]]) -> Result<Vec<Vec<Vec3>>, GpuError> {
        self.ensure_plan(meshes.len(), meshes[0].len())?;
        let result = {
            let ctx = &self.ctx;
            let plan = self
                .plan
                .as_ref()
                .ok_or_else(|| GpuError::Readback("no plan".into()))?;
            upload_columns(&ctx.queue, &plan.space, &plan.input, meshes);
            ctx.checked(|| {
                submit_dispatches(
                    ctx,
                    &plan.clears,
                    &plan.dispatches,
                    &plan.out,
                    &plan.staging,
                )
            })
            .and_then(|()| read_buffer(&ctx.device, &plan.staging))
            .map(|raw: Vec<f32>| unpack_columns(&plan.space, plan.batch, &raw))
        };
        if result.is_err() {
            // The plan's buffers may be what failed: build them again next time.
            self.plan = None;
        }
        result
    }
}

impl CorrBackend for GpuCorrEngine {
    fn describe(&self) -> String {
        format!("gpu: {}", self.ctx.describe())
    }

    fn canonical(&mut self, meshes: &[&[Vec3]]) -> Result<Vec<Vec<Vec3>>, BackendError> {
        check_meshes(meshes)?;
        let mut out = Vec::with_capacity(meshes.len());
        let mut rest = meshes;
        while let Some(first) = rest.first() {
            // Consecutive meshes of one vertex count share a batch, up to the memory budget.
            let cap = self.batch_capacity(first.len());
            let n = rest
                .iter()
                .take(cap)
                .take_while(|m| m.len() == first.len())
                .count();
            out.extend(self.run_batch(&rest[..n])?);
            rest = &rest[n..];
        }
        Ok(out)
    }
}
