//! The plan's multi-dispatch operations, each recorded once per chunk of its column space: a 1x1
//! convolution with its fused prologue and epilogue, instance-norm statistics, and the per-mesh
//! max-pool of a normalized activation; and the one-dispatch fold of a pooled code's bias into a
//! norm (corr-v2).

use super::builder::{Builder, Window, MAX_WINDOW_BYTES};
use super::chunking::Chunking;
use super::chunking::COLS_PER_GROUP;
use super::types::{u, Slot};
use crate::kernels::{Epilogue, Prologue};
use crate::params::{
    FinalizeParams, MatmulParams, MaxpoolParams, PooledBiasParams, RowsParams, StatsParams,
};
use crate::upload::{GpuConv, COLS, GROUP, ROWS, WINDOW_SLACK_FLOATS};
use bytemuck::Zeroable;

/// Output channels one matmul workgroup covers (`TM` in `shaders/matmul.wgsl`; `TN` is
/// [`COLS_PER_GROUP`]).
const TILE_ROWS: usize = 64;

/// What a convolution applies to its input while loading it, with the buffers that needs
/// (see `shaders/matmul.wgsl`).
pub enum Load<'a> {
    Plain,
    /// relu(IN(x)).
    NormRelu {
        stats: &'a wgpu::Buffer,
    },
    /// relu(IN(x) * gamma(id) + beta(id)): SPAdaIN + ReLU.
    SpadainRelu {
        stats: &'a wgpu::Buffer,
        modulation: &'a wgpu::Buffer,
        ident: &'a wgpu::Buffer,
    },
    /// relu(x * gamma(id) + beta(id)): SPAdaIN without the normalization.
    ModulateRelu {
        modulation: &'a wgpu::Buffer,
        ident: &'a wgpu::Buffer,
    },
}

/// What a convolution applies to its output.
pub enum Store<'a> {
    Plain,
    /// Adds this slot (a ResBlock's shortcut).
    Residual(&'a Slot),
    /// 2 * tanh (the network output).
    Tanh2,
}

/// One 1x1 convolution `y = store(conv(load(x)))` over every chunk of a space.
pub struct Matmul<'a> {
    pub conv: &'a GpuConv,
    pub x: &'a Slot,
    pub y: &'a Slot,
    pub load: Load<'a>,
    pub store: Store<'a>,
}

impl<'a> Matmul<'a> {
    /// A plain convolution; `load` and `store` add the fused steps.
    pub fn new(conv: &'a GpuConv, x: &'a Slot, y: &'a Slot) -> Self {
        Self {
            conv,
            x,
            y,
            load: Load::Plain,
            store: Store::Plain,
        }
    }
    pub fn load(self, load: Load<'a>) -> Self {
        Self { load, ..self }
    }
    pub fn store(self, store: Store<'a>) -> Self {
        Self { store, ..self }
    }
}

impl Builder<'_> {
    pub fn matmul(&mut self, space: &Chunking, m: Matmul) {
        let (pro, stats, modulation, ident) = match m.load {
            Load::Plain => (Prologue::Plain, None, None, None),
            Load::NormRelu { stats } => (Prologue::NormRelu, Some(stats), None, None),
            Load::SpadainRelu {
                stats,
                modulation,
                ident,
            } => (
                Prologue::SpadainRelu,
                Some(stats),
                Some(modulation),
                Some(ident),
            ),
            Load::ModulateRelu { modulation, ident } => {
                (Prologue::ModulateRelu, None, Some(modulation), Some(ident))
            }
        };
        let (epi, residual) = match m.store {
            Store::Plain => (Epilogue::Plain, None),
            Store::Residual(r) => (Epilogue::Residual, Some(r)),
            Store::Tanh2 => (Epilogue::Tanh2, None),
        };
        // The kernel declares every binding; a variant that does not read one gets the placeholder.
        let none = self.placeholder.clone();
        let ident = ident.unwrap_or(&none);
        if self.kernels.use_rows {
            self.matmul_rows(space, &m, (pro, epi), ident, residual, [stats, modulation]);
            return;
        }
        let (stats, modulation) = (stats.unwrap_or(&none), modulation.unwrap_or(&none));
        let kernel = self.kernels.matmul(pro, epi);
        for c in 0..space.count {
            let (s, n) = space.range(c);
            let res = residual.map_or(&none, |r| &r[c]);
            let params = MatmulParams {
                out_ch: u(m.conv.out),
                in_ch: u(m.conv.inp),
                cols: u(n),
                col_offset: u(s),
                verts: u(space.verts),
                ..Zeroable::zeroed()
            };
            let buffers = [
                &m.conv.buffer,
                &m.x[c],
                &m.y[c],
                stats,
                modulation,
                ident,
                res,
            ];
            let groups = [
                u(n.div_ceil(COLS_PER_GROUP)),
                u(m.conv.out.div_ceil(TILE_ROWS)),
                1,
            ];
            self.push(kernel, "matmul", params, &buffers, groups);
        }
    }

    /// [`Builder::matmul`] through `shaders/matmul_rows.wgsl`: per chunk, one dispatch per (mesh in the
    /// chunk, block of [`ROWS`] output channels, reduction window), windows in order.
    fn matmul_rows(
        &mut self,
        space: &Chunking,
        m: &Matmul,
        (pro, epi): (Prologue, Epilogue),
        ident: &wgpu::Buffer,
        residual: Option<&Slot>,
        [stats, modulation]: [Option<&wgpu::Buffer>; 2],
    ) {
        let none = self.placeholder.clone();
        let rows = m
            .conv
            .rows
            .as_ref()
            .expect("convolutions are uploaded with row windows when plans use matmul_rows");
        let kernel = self.kernels.matmul_rows(pro, epi);
        // A table the variant does not read is bound to the placeholder window.
        let table = |buffer: Option<&wgpu::Buffer>, offset: u64| {
            let (buffer, offset) = buffer.map_or((&self.placeholder_window, 0), |b| (b, offset));
            Window {
                buffer: buffer.clone(),
                offset,
                size: (WINDOW_SLACK_FLOATS * 4) as u64,
            }
        };
        let windows: Vec<_> = m.conv.windows().collect();
        let mut pushes = Vec::new();
        for c in 0..space.count {
            let (s, n) = space.range(c);
            let res = residual.map_or(&none, |r| &r[c]);
            let (first_mesh, meshes) = space.meshes_in(c);
            for mesh in first_mesh..first_mesh + meshes {
                let seg0 = (mesh * space.verts).max(s) - s;
                let seg_end = ((mesh + 1) * space.verts).min(s + n) - s;
                for block in 0..m.conv.out.div_ceil(ROWS) {
                    for (w, &(k0, kw)) in windows.iter().enumerate() {
                        // (mean, 1/std) of (mesh, k0): the window starts at the 256-byte boundary
                        // below it, which dynamic-offset-free uniform bindings also need.
                        let at = ((mesh * m.conv.inp + k0) * 8) as u64;
                        let stats_offset = at & !255;
                        let flags = u32::from(w == 0) | (u32::from(w + 1 == windows.len()) << 1);
                        let params = RowsParams {
                            out_ch: u(m.conv.out),
                            in_ch: u(m.conv.inp),
                            cols: u(n),
                            col_offset: u(s),
                            verts: u(space.verts),
                            row0: u(block * ROWS),
                            k0: u(k0),
                            kw: u(kw),
                            seg0: u(seg0),
                            seg_cols: u(seg_end - seg0),
                            stats_rem: ((at - stats_offset) / 8) as u32,
                            flags,
                            ..Zeroable::zeroed()
                        };
                        let weights = Window {
                            buffer: rows.clone(),
                            offset: ((block * windows.len() + w) as u64) * MAX_WINDOW_BYTES,
                            size: MAX_WINDOW_BYTES,
                        };
                        let tables = [
                            weights,
                            table(stats, stats_offset),
                            table(modulation, (k0 * 32) as u64),
                        ];
                        let groups = [u((seg_end - seg0).div_ceil(COLS * GROUP)), 1, 1];
                        pushes.push((params, c, res.clone(), tables, groups));
                    }
                }
            }
        }
        for (params, c, res, tables, groups) in pushes {
            let buffers = [&m.conv.buffer, &m.x[c], &m.y[c], ident, &res];
            self.push_windowed(kernel, "matmul_rows", params, &buffers, &tables, groups);
        }
    }

    /// Instance-norm statistics of `x` (`channels` wide): a new `[batch, channels]` buffer of
    /// (mean, 1/std). Each chunk writes Welford partials, then one pass merges them.
    pub fn stats(&mut self, space: &Chunking, x: &Slot, channels: usize) -> wgpu::Buffer {
        // matmul_rows reads statistics through uniform windows.
        let (usage, slack) = if self.kernels.use_rows {
            (
                wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::UNIFORM,
                WINDOW_SLACK_FLOATS,
            )
        } else {
            (wgpu::BufferUsages::COPY_DST, 0)
        };
        let out = self.buffer("stats", self.batch * channels * 2 + slack, usage);
        let partial = self.partial.clone();
        let kernels = self.kernels;
        for (c, xc) in x.iter().enumerate() {
            let (s, n) = space.range(c);
            let (first, meshes) = space.meshes_in(c);
            let params = StatsParams {
                channels: u(channels),
                cols: u(n),
                col_offset: u(s),
                verts: u(space.verts),
                first_mesh: u(first),
                slot: u(c),
                meshes: u(self.batch),
                ..Zeroable::zeroed()
            };
            // One workgroup per (channel, mesh overlapping this chunk).
            let groups = [u(channels), u(meshes), 1];
            self.push(&kernels.stats, "stats", params, &[xc, &partial], groups);
        }
        let params = FinalizeParams {
            channels: u(channels),
            meshes: u(self.batch),
            chunks: u(space.count),
            chunk_cols: u(space.chunk),
            total_cols: u(space.total),
            verts: u(space.verts),
            ..Zeroable::zeroed()
        };
        // finalize.wgsl: one thread per (mesh, channel), 64 per workgroup.
        let groups = [u((self.batch * channels).div_ceil(64)), 1, 1];
        self.push(
            &kernels.finalize,
            "stats",
            params,
            &[&partial, &out],
            groups,
        );
        out
    }

    /// Max-pools `relu(IN(x))` (`channels` wide, normalized with `stats`) over each mesh's vertices
    /// into `pooled` (`[batch, channels]`, which must be zeroed before every run: chunks combine by
    /// atomic max, see `shaders/maxpool.wgsl`).
    pub fn maxpool(
        &mut self,
        space: &Chunking,
        x: &Slot,
        stats: &wgpu::Buffer,
        channels: usize,
        pooled: &wgpu::Buffer,
    ) {
        let kernels = self.kernels;
        for (c, xc) in x.iter().enumerate() {
            let (s, n) = space.range(c);
            let (first, meshes) = space.meshes_in(c);
            let params = MaxpoolParams {
                channels: u(channels),
                cols: u(n),
                col_offset: u(s),
                verts: u(space.verts),
                first_mesh: u(first),
                ..Zeroable::zeroed()
            };
            let buffers = [xc, stats, pooled];
            // One workgroup per (channel, mesh overlapping this chunk).
            let groups = [u(channels), u(meshes), 1];
            self.push(&kernels.maxpool, "maxpool", params, &buffers, groups);
        }
    }

    /// corr-v2: adds `global(pooled)` (a 1x1 convolution of each mesh's pooled code) after the norm
    /// that `stats` describes, by shifting its mean in place (see `shaders/pooled_bias.wgsl`).
    pub fn pooled_bias(&mut self, global: &GpuConv, pooled: &wgpu::Buffer, stats: &wgpu::Buffer) {
        let params = PooledBiasParams {
            out_ch: u(global.out),
            in_ch: u(global.inp),
            meshes: u(self.batch),
            ..Zeroable::zeroed()
        };
        // One thread per (mesh, output channel), 64 per workgroup.
        let groups = [u((self.batch * global.out).div_ceil(64)), 1, 1];
        let kernels = self.kernels;
        self.push(
            &kernels.pooled_bias,
            "pooled_bias",
            params,
            &[&global.buffer, pooled, stats],
            groups,
        );
    }
}
