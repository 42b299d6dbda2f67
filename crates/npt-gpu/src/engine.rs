//! The GPU backend: weights uploaded once, a cached dispatch plan per input shape.

use crate::context::GpuContext;
use crate::error::GpuError;
use crate::kernels::{Kernels, MatmulKernel};
use crate::plan::{self, Chunking, Dispatch, Plan, Shape, MAX_WINDOW_BYTES};
use crate::upload::GpuNetwork;
use glam::Vec3;
use npt_core::backend::{check_inputs, Backend, BackendError};
use npt_core::resample::{resample_map, DEFAULT_SEED};
use npt_core::{ModelConfig, Network};

/// Tuning knobs; the defaults suit real use.
#[derive(Debug, Clone)]
pub struct EngineOptions {
    /// Cap on the bytes of one storage binding (default: the adapter's limit). Lower it to exercise
    /// vertex chunking on small meshes.
    pub max_binding_bytes: Option<u64>,
    /// Device memory one batch may use for activations; larger batches are split.
    pub memory_budget_bytes: u64,
    /// Seed of the pose-to-identity resampling map used when vertex counts differ.
    pub resample_seed: u64,
    /// Cap on workgroups per dispatch dimension (default: the adapter's limit, 65,535 on most).
    /// Lower it to exercise chunking by dispatch size.
    pub max_workgroups_per_dimension: Option<u32>,
    /// Which convolution kernel runs (default: `$NPT_MATMUL`, else chosen by the adapter).
    pub matmul: MatmulKernel,
}

impl Default for EngineOptions {
    fn default() -> Self {
        Self {
            max_binding_bytes: None,
            memory_budget_bytes: 2 << 30,
            resample_seed: DEFAULT_SEED,
            max_workgroups_per_dimension: None,
            matmul: MatmulKernel::from_env(),
        }
    }
}

/// What bounds a chunk: the adapter's binding and workgroup limits, or the options' lower ones.
pub(crate) fn limits(ctx: &GpuContext, opts: &EngineOptions) -> plan::Limits {
    let groups = ctx.limits.max_compute_workgroups_per_dimension;
    let binding = ctx.max_binding_bytes();
    plan::Limits {
        max_binding_bytes: opts.max_binding_bytes.map_or(binding, |m| m.min(binding)),
        max_groups: opts
            .max_workgroups_per_dimension
            .map_or(groups, |m| m.min(groups)),
    }
}

/// Whether plans on `ctx` record `shaders/matmul_rows.wgsl` instead of the tiled kernel.
pub(crate) fn use_rows(ctx: &GpuContext, opts: &EngineOptions) -> bool {
    match opts.matmul {
        // The kernel binds 64 KiB uniform windows; Vulkan only promises 16 KiB.
        MatmulKernel::Auto => {
            ctx.is_software() && ctx.limits.max_uniform_buffer_binding_size >= MAX_WINDOW_BYTES
        }
        MatmulKernel::Tiled => false,
        MatmulKernel::Rows => true,
    }
}

pub struct GpuEngine {
    ctx: GpuContext,
    kernels: Kernels,
    net: GpuNetwork,
    config: ModelConfig,
    opts: EngineOptions,
    plan: Option<Plan>,
}

impl GpuEngine {
    pub fn new(ctx: GpuContext, network: &Network, opts: EngineOptions) -> Self {
        let rows = use_rows(&ctx, &opts);
        let kernels = Kernels::new(&ctx.device, rows);
        let net = GpuNetwork::upload(&ctx.device, network, rows);
        Self {
            ctx,
            kernels,
            net,
            config: network.config,
            opts,
            plan: None,
        }
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The convolution kernel this engine's plans record (`Tiled` or `Rows`, never `Auto`).
    pub fn matmul_kernel(&self) -> MatmulKernel {
        if self.kernels.use_rows {
            MatmulKernel::Rows
        } else {
            MatmulKernel::Tiled
        }
    }

    /// Number of vertex chunks the last plan used (encoder, decoder).
    pub fn last_chunks(&self) -> Option<(usize, usize)> {
        self.plan.as_ref().map(|p| (p.enc.count, p.dec.count))
    }

    /// How many poses run as one GPU batch for these vertex counts.
    pub fn batch_capacity(&self, pose_verts: usize, identity_verts: usize) -> usize {
        let c = &self.config;
        let enc = (c.encoder_widths.iter().sum::<usize>() + 3) * pose_verts;
        let dec = (4 * c.max_width() + 3) * identity_verts;
        let per_mesh = ((enc + dec) * 4) as u64;
        (self.opts.memory_budget_bytes / per_mesh.max(1)).max(1) as usize
    }

    fn ensure_plan(&mut self, shape: Shape) -> Result<(), GpuError> {
        if self.plan.as_ref().is_some_and(|p| p.shape == shape) {
            return Ok(());
        }
        let max_cols = shape.batch.max(1) * shape.pose_verts.max(shape.identity_verts);
        if max_cols > u32::MAX as usize / 4 {
            return Err(GpuError::TooLarge(format!(
                "{max_cols} vertices in one batch exceed what 32-bit indices address"
            )));
        }
        self.plan = None; // free the old buffers first
        let resample = match self.config.variant {
            npt_core::Variant::InstanceNorm => resample_map(
                shape.pose_verts,
                shape.identity_verts,
                self.opts.resample_seed,
            ),
            npt_core::Variant::MaxPool => None,
        };
        let limits = limits(&self.ctx, &self.opts);
        let plan = self.ctx.checked(|| {
            plan::build(
                &self.ctx,
                &self.kernels,
                &self.net,
                &self.config,
                shape,
                limits,
                resample,
            )
        })?;
        self.plan = Some(plan);
        Ok(())
    }

    /// The plan for these inputs (built or reused) with the inputs uploaded into it.
    fn prepare(
        &mut self,
        identity: &[Vec3],
        poses: &[&[Vec3]],
    ) -> Result<(&GpuContext, &Plan), GpuError> {
        self.ensure_plan(Shape {
            batch: poses.len(),
            pose_verts: poses[0].len(),
            identity_verts: identity.len(),
        })?;
        let plan = self
            .plan
            .as_ref()
            .ok_or_else(|| GpuError::Readback("no plan".into()))?;
        upload_inputs(&self.ctx.queue, plan, identity, poses);
        Ok((&self.ctx, plan))
    }

    fn run_batch(
        &mut self,
        identity: &[Vec3],
        poses: &[&[Vec3]],
    ) -> Result<Vec<Vec<Vec3>>, GpuError> {
        let result = {
            let (ctx, plan) = self.prepare(identity, poses)?;
            ctx.checked(|| submit(ctx, plan))
                .and_then(|()| read_buffer(&ctx.device, &plan.staging))
                .map(|raw| unpack_output(plan, &raw))
        };
        if result.is_err() {
            // The plan's buffers may be what failed: build them again next time.
            self.plan = None;
        }
        result
    }
}

/// Records and submits one forward pass of `plan` (its inputs already uploaded).
fn submit(ctx: &GpuContext, plan: &Plan) {
    submit_dispatches(
        ctx,
        &plan.clears,
        &plan.dispatches,
        &plan.out,
        &plan.staging,
    );
}

/// Zeroes `clears`, runs `dispatches` in one compute pass and copies the `out` buffers one after
/// another into `staging`.
pub(crate) fn submit_dispatches(
    ctx: &GpuContext,
    clears: &[wgpu::Buffer],
    dispatches: &[Dispatch],
    out: &[wgpu::Buffer],
    staging: &wgpu::Buffer,
) {
    let mut enc = ctx.device.create_command_encoder(&Default::default());
    for b in clears {
        enc.clear_buffer(b, 0, None);
    }
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        for d in dispatches {
            pass.set_pipeline(&d.pipeline);
            pass.set_bind_group(0, &d.bind_group, &[d.offset]);
            pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
        }
    }
    let mut offset = 0u64;
    for o in out {
        enc.copy_buffer_to_buffer(o, 0, staging, offset, o.size().min(staging.size() - offset));
        offset += o.size();
    }
    ctx.queue.submit([enc.finish()]);
}

/// Decoder chunks' `[3, cols]` outputs back into one vertex list per mesh.
fn unpack_output(plan: &Plan, raw: &[f32]) -> Vec<Vec<Vec3>> {
    unpack_columns(&plan.dec, plan.shape.batch, raw)
}

/// A space's `[3, cols]` chunks, read back one after another, as one vertex list per mesh.
pub(crate) fn unpack_columns(space: &Chunking, batch: usize, raw: &[f32]) -> Vec<Vec<Vec3>> {
    let v = space.verts;
    let mut result = vec![vec![Vec3::ZERO; v]; batch];
    let mut base = 0;
    for c in 0..space.count {
        let (s, n) = space.range(c);
        for j in 0..n {
            let g = s + j;
            result[g / v][g % v] =
                Vec3::new(raw[base + j], raw[base + n + j], raw[base + 2 * n + j]);
        }
        base += 3 * n;
    }
    result
}

/// Pose xyz channel-major per encoder chunk, identity xyz vertex-major.
fn upload_inputs(queue: &wgpu::Queue, plan: &Plan, identity: &[Vec3], poses: &[&[Vec3]]) {
    upload_columns(queue, &plan.enc, &plan.pose_in, poses);
    let id: Vec<f32> = identity.iter().flat_map(|p| p.to_array()).collect();
    queue.write_buffer(&plan.ident, 0, bytemuck::cast_slice(&id));
}

/// The xyz of `meshes` (one after another, `space.verts` each) channel-major per chunk of `space`.
pub(crate) fn upload_columns(
    queue: &wgpu::Queue,
    space: &Chunking,
    buffers: &[wgpu::Buffer],
    meshes: &[&[Vec3]],
) {
    let v = space.verts;
    for (c, buf) in buffers.iter().enumerate() {
        let (s, n) = space.range(c);
        let mut data = vec![0f32; 3 * n];
        for j in 0..n {
            let g = s + j;
            let p = meshes[g / v][g % v];
            data[j] = p.x;
            data[n + j] = p.y;
            data[2 * n + j] = p.z;
        }
        queue.write_buffer(buf, 0, bytemuck::cast_slice(&data));
    }
}

impl GpuEngine {
    /// GPU time per kernel family (ms) for one forward pass of this shape, from timestamp queries,
    /// each dispatch in its own pass. `None` when the adapter has no timestamp queries.
    fn profile_kernels(
        &mut self,
        identity: &[Vec3],
        poses: &[&[Vec3]],
    ) -> Result<Option<Vec<(&'static str, f64)>>, BackendError> {
        check_inputs(identity, poses)?;
        if !self.ctx.timestamps {
            return Ok(None);
        }
        let (ctx, plan) = self.prepare(identity, poses)?;
        let dev = &ctx.device;
        let n = (plan.dispatches.len() * 2).min(wgpu::QUERY_SET_MAX_QUERIES as usize) as u32;
        let qs = dev.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("kernel timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: n,
        });
        let bytes = u64::from(n) * 8;
        let resolve = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamps"),
            size: bytes,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let read = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamps readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = dev.create_command_encoder(&Default::default());
        for b in &plan.clears {
            enc.clear_buffer(b, 0, None);
        }
        for (i, d) in plan.dispatches.iter().enumerate() {
            let timed = (2 * i as u32 + 1) < n;
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(d.label),
                timestamp_writes: timed.then(|| wgpu::ComputePassTimestampWrites {
                    query_set: &qs,
                    beginning_of_pass_write_index: Some(2 * i as u32),
                    end_of_pass_write_index: Some(2 * i as u32 + 1),
                }),
            });
            pass.set_pipeline(&d.pipeline);
            pass.set_bind_group(0, &d.bind_group, &[d.offset]);
            pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
        }
        enc.resolve_query_set(&qs, 0..n, &resolve, 0);
        enc.copy_buffer_to_buffer(&resolve, 0, &read, 0, bytes);
        ctx.queue.submit([enc.finish()]);
        let ticks: Vec<u64> = read_buffer(dev, &read)?;
        let period = f64::from(ctx.queue.get_timestamp_period()) * 1e-6; // ticks -> ms
        let mut per: Vec<(&'static str, f64)> = Vec::new();
        for (i, d) in plan.dispatches.iter().enumerate().take(n as usize / 2) {
            let ms = ticks[2 * i + 1].saturating_sub(ticks[2 * i]) as f64 * period;
            match per.iter_mut().find(|(l, _)| *l == d.label) {
                Some((_, t)) => *t += ms,
                None => per.push((d.label, ms)),
            }
        }
        Ok(Some(per))
    }
}

/// Maps a MAP_READ buffer after the queue finishes and copies it out.
pub(crate) fn read_buffer<T: bytemuck::Pod>(
    device: &wgpu::Device,
    buf: &wgpu::Buffer,
) -> Result<Vec<T>, GpuError> {
    let slice = buf.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: None,
        })
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    rx.recv()
        .map_err(|e| GpuError::Readback(e.to_string()))?
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    let out = {
        let view = slice
            .get_mapped_range()
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        bytemuck::cast_slice(&view).to_vec()
    };
    buf.unmap();
    Ok(out)
}

impl Backend for GpuEngine {
    fn describe(&self) -> String {
        format!("gpu: {}", self.ctx.describe())
    }

    fn forward(
        &mut self,
        identity: &[Vec3],
        poses: &[&[Vec3]],
    ) -> Result<Vec<Vec<Vec3>>, BackendError> {
        check_inputs(identity, poses)?;
        let cap = self.batch_capacity(poses[0].len(), identity.len());
        let mut out = Vec::with_capacity(poses.len());
        for group in poses.chunks(cap) {
            out.extend(self.run_batch(identity, group)?);
        }
        Ok(out)
    }

    fn kernel_profile(
        &mut self,
        identity: &[Vec3],
        poses: &[&[Vec3]],
    ) -> Result<Option<Vec<(&'static str, f64)>>, BackendError> {
        self.profile_kernels(identity, poses)
    }
}
