//! The dispatch plan for one input shape: buffers, per-dispatch parameters and bind groups, built once
//! and replayed for every call with the same (batch, pose vertices, identity vertices).
//!
//! Activations are channel-major `[C, columns]`, where the columns of a batch are its meshes' vertices
//! one mesh after another. Columns are split into chunks so that no binding exceeds the adapter's
//! storage-binding limit; every kernel runs per chunk, and instance-norm statistics are merged across
//! chunks (Welford partials per chunk, merged in `finalize`).

// Chunk indices address several per-chunk buffer lists and column ranges at once.
#![allow(clippy::needless_range_loop)]

use crate::kernels::{Epilogue, Kernel, Kernels, Prologue, PARAM_WORDS};
use crate::upload::{GpuConv, GpuNetwork};
use npt_core::config::{ModelConfig, Variant};

/// Columns of one space (pose or identity vertices of every mesh in the batch) split into chunks.
#[derive(Debug, Clone, Copy)]
pub struct Chunking {
    pub total: usize,
    pub chunk: usize,
    pub count: usize,
    /// Vertices per mesh in this space.
    pub verts: usize,
}

impl Chunking {
    fn new(total: usize, max_chunk: usize, verts: usize) -> Self {
        let chunk = max_chunk.min(total).max(1);
        Self {
            total,
            chunk,
            count: total.div_ceil(chunk),
            verts,
        }
    }
    /// (first column, column count) of chunk `k`.
    pub fn range(&self, k: usize) -> (usize, usize) {
        let s = k * self.chunk;
        (s, self.chunk.min(self.total - s))
    }
    fn meshes_in(&self, k: usize) -> (usize, usize) {
        let (s, n) = self.range(k);
        let first = s / self.verts;
        let last = (s + n - 1) / self.verts;
        (first, last - first + 1)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    pub batch: usize,
    pub pose_verts: usize,
    pub identity_verts: usize,
}

struct PendingDispatch {
    kernel: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    buffers: Vec<wgpu::Buffer>,
    params: [u32; PARAM_WORDS],
    groups: [u32; 3],
    label: &'static str,
}

pub struct Dispatch {
    pub pipeline: wgpu::ComputePipeline,
    pub bind_group: wgpu::BindGroup,
    pub offset: u32,
    pub groups: [u32; 3],
    /// Kernel family, for the per-kernel timing breakdown.
    pub label: &'static str,
}

pub struct Plan {
    pub shape: Shape,
    pub enc: Chunking,
    pub dec: Chunking,
    /// Pose xyz per encoder chunk, `[3, cols]`.
    pub pose_in: Vec<wgpu::Buffer>,
    /// Identity xyz `[vi, 3]`.
    pub ident: wgpu::Buffer,
    /// Network output per decoder chunk, `[3, cols]`.
    pub out: Vec<wgpu::Buffer>,
    pub staging: wgpu::Buffer,
    /// Zeroed before every run (max-pool accumulator).
    pub clears: Vec<wgpu::Buffer>,
    pub dispatches: Vec<Dispatch>,
    /// Bytes of device memory the plan holds.
    pub bytes: u64,
}

struct Builder<'a> {
    device: &'a wgpu::Device,
    pending: Vec<PendingDispatch>,
    dummy: wgpu::Buffer,
    bytes: u64,
}

impl Builder<'_> {
    fn buffer(&mut self, label: &str, floats: usize, extra: wgpu::BufferUsages) -> wgpu::Buffer {
        let size = (floats.max(4) * 4) as u64;
        self.bytes += size;
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::STORAGE | extra,
            mapped_at_creation: false,
        })
    }

    fn push(
        &mut self,
        k: &Kernel,
        label: &'static str,
        params: [u32; PARAM_WORDS],
        buffers: &[&wgpu::Buffer],
        groups: [u32; 3],
    ) {
        self.pending.push(PendingDispatch {
            kernel: k.pipeline.clone(),
            layout: k.layout.clone(),
            buffers: buffers.iter().map(|b| (*b).clone()).collect(),
            params,
            groups,
            label,
        });
    }
}

fn u(x: usize) -> u32 {
    x as u32
}

/// Per-chunk activation buffers of one "slot".
type Slot = Vec<wgpu::Buffer>;

struct Ctx<'a> {
    k: &'a Kernels,
    partial: wgpu::Buffer,
    batch: usize,
}

impl Ctx<'_> {
    #[allow(clippy::too_many_arguments)]
    fn matmul(
        &self,
        b: &mut Builder,
        conv: &GpuConv,
        space: &Chunking,
        x: &Slot,
        y: &Slot,
        pro: Prologue,
        stats: &wgpu::Buffer,
        modulation: &wgpu::Buffer,
        ident: &wgpu::Buffer,
        epi: Epilogue,
        residual: Option<&Slot>,
    ) {
        let kern = self.k.matmul(pro, epi);
        for c in 0..space.count {
            let (s, n) = space.range(c);
            let res = residual.map_or(&b.dummy, |r| &r[c]).clone();
            b.push(
                kern,
                "matmul",
                [
                    u(conv.out),
                    u(conv.inp),
                    u(n),
                    u(s),
                    u(space.verts),
                    0,
                    0,
                    0,
                ],
                &[&conv.buffer, &x[c], &y[c], stats, modulation, ident, &res],
                [u(n.div_ceil(64)), u(conv.out.div_ceil(64)), 1],
            );
        }
    }

    /// Instance-norm statistics of `x` (`channels` wide) into `out` (`[batch, channels]` mean, 1/std).
    fn stats(
        &self,
        b: &mut Builder,
        space: &Chunking,
        x: &Slot,
        channels: usize,
        out: &wgpu::Buffer,
    ) {
        for c in 0..space.count {
            let (s, n) = space.range(c);
            let (first, meshes) = space.meshes_in(c);
            b.push(
                &self.k.stats,
                "stats",
                [
                    u(channels),
                    u(n),
                    u(s),
                    u(space.verts),
                    u(first),
                    u(c),
                    u(self.batch),
                    0,
                ],
                &[&x[c], &self.partial],
                [u(channels), u(meshes), 1],
            );
        }
        b.push(
            &self.k.finalize,
            "stats",
            [
                u(channels),
                u(self.batch),
                u(space.count),
                u(space.chunk),
                u(space.total),
                u(space.verts),
                0,
                0,
            ],
            &[&self.partial, out],
            [u((self.batch * channels).div_ceil(64)), 1, 1],
        );
    }
}

/// What bounds a chunk's column count on this adapter.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Bytes of one storage binding.
    pub max_binding_bytes: u64,
    /// Workgroups per dispatch dimension: kernels put columns / 64 workgroups on X.
    pub max_groups: u32,
}

/// Columns one workgroup covers along X (matmul tile width, concat's workgroup width).
const COLS_PER_GROUP: usize = 64;

/// Largest column count per chunk such that a `width`-channel activation fits one binding and
/// its dispatches stay within the workgroup limit; a multiple of the matmul tile so only the last
/// chunk has a ragged edge.
pub fn max_chunk_cols(limits: Limits, width: usize) -> usize {
    let by_binding = (limits.max_binding_bytes / (width as u64 * 4)) as usize;
    let by_groups = limits.max_groups.max(1) as usize * COLS_PER_GROUP;
    let cols = by_binding.min(by_groups);
    if cols >= COLS_PER_GROUP {
        cols / COLS_PER_GROUP * COLS_PER_GROUP
    } else {
        cols.max(1)
    }
}

#[allow(clippy::too_many_arguments)]
pub fn build(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    kernels: &Kernels,
    net: &GpuNetwork,
    config: &ModelConfig,
    shape: Shape,
    limits: Limits,
    uniform_align: u32,
    resample: Option<Vec<u32>>,
) -> Plan {
    let [e1, e2, e3] = config.encoder_widths;
    let [d1, d2, d3] = config.decoder_widths;
    let enc_width = e1.max(e2).max(e3);
    let dec_width = config.bottleneck().max(d1).max(d2).max(d3);
    let enc = Chunking::new(
        shape.batch * shape.pose_verts,
        max_chunk_cols(limits, enc_width),
        shape.pose_verts,
    );
    let dec = Chunking::new(
        shape.batch * shape.identity_verts,
        max_chunk_cols(limits, dec_width),
        shape.identity_verts,
    );
    let dummy = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("unused binding"),
        size: 16,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let mut b = Builder {
        device,
        pending: Vec::new(),
        dummy: dummy.clone(),
        bytes: 0,
    };
    let copy_dst = wgpu::BufferUsages::COPY_DST;
    let slot = |b: &mut Builder, label: &str, space: &Chunking, width: usize, usage| -> Slot {
        (0..space.count)
            .map(|c| b.buffer(label, width * space.range(c).1, usage))
            .collect()
    };
    let batch = shape.batch;
    let stats_buf = |b: &mut Builder, c: usize| b.buffer("stats", batch * c * 2, copy_dst);
    let partial_floats = enc.count.max(dec.count) * batch * enc_width.max(dec_width) * 4;
    let ctx = Ctx {
        k: kernels,
        partial: b.buffer("partial stats", partial_floats, copy_dst),
        batch,
    };

    let pose_in = slot(&mut b, "pose xyz", &enc, 3, copy_dst);
    let ident = b.buffer("identity xyz", shape.identity_verts * 3, copy_dst);
    let idx_data: Vec<u32> = resample.unwrap_or_else(|| (0..shape.identity_verts as u32).collect());
    let idx = b.buffer("resample map", shape.identity_verts, copy_dst);
    let pooled = b.buffer("pooled", batch * e3, copy_dst);

    // Encoder: conv -> IN -> ReLU three times; IN+ReLU are applied by the next consumer's prologue.
    let ea = slot(&mut b, "enc a", &enc, e1.max(e3), copy_dst);
    let eb = slot(&mut b, "enc b", &enc, e2, copy_dst);
    let s_enc = [
        stats_buf(&mut b, e1),
        stats_buf(&mut b, e2),
        stats_buf(&mut b, e3),
    ];
    let plain = Prologue::Plain;
    let norm = Prologue::NormRelu;
    let none = Epilogue::Plain;
    ctx.matmul(
        &mut b,
        &net.encoder[0],
        &enc,
        &pose_in,
        &ea,
        plain,
        &dummy,
        &dummy,
        &dummy,
        none,
        None,
    );
    ctx.stats(&mut b, &enc, &ea, e1, &s_enc[0]);
    ctx.matmul(
        &mut b,
        &net.encoder[1],
        &enc,
        &ea,
        &eb,
        norm,
        &s_enc[0],
        &dummy,
        &dummy,
        none,
        None,
    );
    ctx.stats(&mut b, &enc, &eb, e2, &s_enc[1]);
    ctx.matmul(
        &mut b,
        &net.encoder[2],
        &enc,
        &eb,
        &ea,
        norm,
        &s_enc[1],
        &dummy,
        &dummy,
        none,
        None,
    );
    ctx.stats(&mut b, &enc, &ea, e3, &s_enc[2]);

    // Decoder input: pose features paired with (or pooled onto) identity vertices, plus identity xyz.
    let p: [Slot; 4] = std::array::from_fn(|_| slot(&mut b, "dec", &dec, dec_width, copy_dst));
    let maxpool = config.variant == Variant::MaxPool;
    if maxpool {
        for c in 0..enc.count {
            let (s, n) = enc.range(c);
            let (first, meshes) = enc.meshes_in(c);
            b.push(
                &kernels.maxpool,
                "maxpool",
                [u(e3), u(n), u(s), u(enc.verts), u(first), 0, 0, 0],
                &[&ea[c], &s_enc[2], &pooled],
                [u(e3), u(meshes), 1],
            );
        }
    }
    for c in 0..dec.count {
        let (s, n) = dec.range(c);
        let passes = if maxpool { 1 } else { enc.count };
        for j in 0..passes {
            let (es, en) = enc.range(j);
            b.push(
                if maxpool {
                    &kernels.concat_pooled
                } else {
                    &kernels.concat_gather
                },
                "concat",
                [
                    u(e3),
                    u(n),
                    u(s),
                    u(shape.identity_verts),
                    u(shape.pose_verts),
                    u(es),
                    u(en),
                    u32::from(j == 0),
                ],
                &[&ea[j], &s_enc[2], &pooled, &idx, &ident, &p[0][c]],
                [u(n.div_ceil(64)), u((e3 + 3).div_ceil(4)), 1],
            );
        }
    }

    // Decoder: conv_k, then SPAdaIN ResBlock k; block input in p[1], output in p[0].
    for k in 0..3 {
        let width = config.decoder_widths[k];
        let blk = &net.blocks[k];
        ctx.matmul(
            &mut b,
            &net.decoder[k],
            &dec,
            &p[0],
            &p[1],
            plain,
            &dummy,
            &dummy,
            &dummy,
            none,
            None,
        );
        // The max-pool variant's first block modulates without normalizing: no statistics needed.
        let normalize = !(maxpool && k == 0);
        let pro = if normalize {
            Prologue::SpadainRelu
        } else {
            Prologue::ModulateRelu
        };
        let s_in = stats_buf(&mut b, width);
        let s_mid = stats_buf(&mut b, width);
        if normalize {
            ctx.stats(&mut b, &dec, &p[1], width, &s_in);
        }
        ctx.matmul(
            &mut b,
            &blk.conv_res,
            &dec,
            &p[1],
            &p[2],
            pro,
            &s_in,
            &blk.spadain_res,
            &ident,
            none,
            None,
        );
        ctx.matmul(
            &mut b,
            &blk.conv1,
            &dec,
            &p[1],
            &p[3],
            pro,
            &s_in,
            &blk.spadain1,
            &ident,
            none,
            None,
        );
        if normalize {
            ctx.stats(&mut b, &dec, &p[3], width, &s_mid);
        }
        ctx.matmul(
            &mut b,
            &blk.conv2,
            &dec,
            &p[3],
            &p[0],
            pro,
            &s_mid,
            &blk.spadain2,
            &ident,
            Epilogue::Residual,
            Some(&p[2]),
        );
    }
    let out = slot(&mut b, "output", &dec, 3, wgpu::BufferUsages::COPY_SRC);
    ctx.matmul(
        &mut b,
        &net.decoder[3],
        &dec,
        &p[0],
        &out,
        plain,
        &dummy,
        &dummy,
        &dummy,
        Epilogue::Tanh2,
        None,
    );

    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: (dec.total * 3 * 4) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });

    // One uniform buffer holds every dispatch's parameters at aligned dynamic offsets.
    let stride = (PARAM_WORDS * 4).max(uniform_align as usize);
    let mut bytes = vec![0u8; stride * b.pending.len().max(1)];
    for (i, d) in b.pending.iter().enumerate() {
        bytes[i * stride..i * stride + PARAM_WORDS * 4]
            .copy_from_slice(bytemuck::cast_slice(&d.params));
    }
    let uniforms = wgpu::util::DeviceExt::create_buffer_init(
        device,
        &wgpu::util::BufferInitDescriptor {
            label: Some("dispatch parameters"),
            contents: &bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        },
    );
    let dispatches = b
        .pending
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let mut entries = vec![wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &uniforms,
                    offset: 0,
                    size: wgpu::BufferSize::new((PARAM_WORDS * 4) as u64),
                }),
            }];
            for (k, buf) in d.buffers.iter().enumerate() {
                entries.push(wgpu::BindGroupEntry {
                    binding: k as u32 + 1,
                    resource: buf.as_entire_binding(),
                });
            }
            Dispatch {
                pipeline: d.kernel.clone(),
                bind_group: device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some(d.label),
                    layout: &d.layout,
                    entries: &entries,
                }),
                offset: (i * stride) as u32,
                groups: d.groups,
                label: d.label,
            }
        })
        .collect();
    let plan = Plan {
        shape,
        enc,
        dec,
        pose_in,
        ident,
        out,
        staging,
        clears: vec![pooled],
        dispatches,
        bytes: b.bytes,
    };
    // The resample map depends only on the shape: upload it once.
    queue.write_buffer(&idx, 0, bytemuck::cast_slice(&idx_data));
    plan
}
