//! The dispatch plan for one input shape: buffers, per-dispatch parameters and bind groups, built once
//! and replayed for every call with the same (batch, pose vertices, identity vertices).
//!
//! Activations are channel-major `[C, columns]`, where the columns of a batch are its meshes' vertices
//! one mesh after another. Columns are split into chunks so that no binding exceeds the adapter's
//! storage-binding limit; every kernel runs per chunk, and instance-norm statistics are merged across
//! chunks (Welford partials per chunk, merged in `finalize`).
//!
//! [`build`] walks the network once: encoder, decoder input, decoder ResBlocks, output convolution.
//! Each stage creates the buffers it writes and returns what later stages read.

mod builder;
mod chunking;
pub mod corr;
mod ops;
mod types;

use crate::context::GpuContext;
use crate::kernels::Kernels;
use crate::params::ConcatParams;
use crate::upload::{GpuBlock, GpuNetwork};
use builder::Builder;
pub use builder::MAX_WINDOW_BYTES;
use chunking::COLS_PER_GROUP;
pub use chunking::{Chunking, Limits};
use npt_core::config::{ModelConfig, Variant};
use ops::{Load, Matmul, Store};
use types::{u, Slot, COPY_DST};
pub use types::{Dispatch, Shape};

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
}

/// Records every dispatch of one forward pass for `shape`, and the buffers they use.
pub fn build(
    ctx: &GpuContext,
    kernels: &Kernels,
    net: &GpuNetwork,
    config: &ModelConfig,
    shape: Shape,
    limits: Limits,
    resample: Option<Vec<u32>>,
) -> Plan {
    let (enc, dec) = chunking::spaces(config, shape, limits);
    let mut b = Builder::new(&ctx.device, kernels, shape.batch, &enc, &dec);
    let encoded = encoder(&mut b, net, config, &enc);
    let input = decoder_input(&mut b, &ctx.queue, config, &enc, &dec, &encoded, resample);
    let out = decoder(&mut b, net, config, &dec, &input);
    let dispatches = b.finish(ctx.limits.min_uniform_buffer_offset_alignment);
    Plan {
        shape,
        enc,
        dec,
        pose_in: encoded.pose_in,
        ident: input.ident,
        out,
        staging: readback_buffer(&ctx.device, &dec),
        clears: vec![input.pooled],
        dispatches,
    }
}

/// The encoder's input and what the decoder input reads of it.
struct Encoded {
    /// Pose xyz per chunk, `[3, cols]`, uploaded before every run.
    pose_in: Slot,
    /// Last convolution's raw output, `[e3, cols]`; consumers apply IN + ReLU with `stats`.
    features: Slot,
    stats: wgpu::Buffer,
}

/// Encoder: conv -> IN -> ReLU three times; IN+ReLU are applied by the next consumer's prologue.
fn encoder(b: &mut Builder, net: &GpuNetwork, config: &ModelConfig, enc: &Chunking) -> Encoded {
    let [e1, e2, e3] = config.encoder_widths;
    let pose_in = b.slot("pose xyz", enc, 3, COPY_DST);
    // Two slots ping-pong: the first holds layers 1 and 3.
    let ea = b.slot("enc a", enc, e1.max(e3), COPY_DST);
    let eb = b.slot("enc b", enc, e2, COPY_DST);
    b.matmul(enc, Matmul::new(&net.encoder[0], &pose_in, &ea));
    let s1 = b.stats(enc, &ea, e1);
    let conv2 = Matmul::new(&net.encoder[1], &ea, &eb);
    b.matmul(enc, conv2.load(Load::NormRelu { stats: &s1 }));
    let s2 = b.stats(enc, &eb, e2);
    let conv3 = Matmul::new(&net.encoder[2], &eb, &ea);
    b.matmul(enc, conv3.load(Load::NormRelu { stats: &s2 }));
    let stats = b.stats(enc, &ea, e3);
    Encoded {
        pose_in,
        features: ea,
        stats,
    }
}

/// The decoder's input and the buffers it is made from.
struct DecoderInput {
    /// Identity xyz `[vi, 3]`, uploaded before every run; SPAdaIN reads it too.
    ident: wgpu::Buffer,
    /// Pose vertex of each identity vertex `[vi]`.
    resample: wgpu::Buffer,
    /// Max-pool accumulator `[batch, e3]`, zeroed before every run (unused by the other variant).
    pooled: wgpu::Buffer,
    /// `[e3 + 3, cols]` per decoder chunk: pose features, then identity xyz.
    x: Slot,
}

/// Decoder input: pose features paired with (or pooled onto) identity vertices, plus identity xyz.
fn decoder_input(
    b: &mut Builder,
    queue: &wgpu::Queue,
    config: &ModelConfig,
    enc: &Chunking,
    dec: &Chunking,
    encoded: &Encoded,
    resample: Option<Vec<u32>>,
) -> DecoderInput {
    let vi = dec.verts;
    let input = DecoderInput {
        ident: b.buffer("identity xyz", vi * 3, COPY_DST),
        resample: b.buffer("resample map", vi, COPY_DST),
        pooled: b.buffer("pooled", b.batch * config.encoder_widths[2], COPY_DST),
        x: b.slot("dec", dec, dec.width, COPY_DST),
    };
    // The map depends only on the shape: uploaded once, here.
    let map: Vec<u32> = resample.unwrap_or_else(|| (0..u(vi)).collect());
    queue.write_buffer(&input.resample, 0, bytemuck::cast_slice(&map));
    if config.variant == Variant::MaxPool {
        input.pool(b, enc, config.encoder_widths[2], encoded);
    }
    input.concat(b, config, enc, dec, encoded);
    input
}

impl DecoderInput {
    /// Max-pools relu(IN(encoder features)) over each mesh into `pooled` (atomic max across chunks).
    fn pool(&self, b: &mut Builder, enc: &Chunking, e3: usize, encoded: &Encoded) {
        b.maxpool(enc, &encoded.features, &encoded.stats, e3, &self.pooled);
    }

    /// Fills `x`: per decoder chunk, one pass per encoder chunk gathering the features of the pose
    /// vertices it holds (instance norm), or one pass repeating the pooled vector (max-pool).
    fn concat(
        &self,
        b: &mut Builder,
        config: &ModelConfig,
        enc: &Chunking,
        dec: &Chunking,
        encoded: &Encoded,
    ) {
        let e3 = config.encoder_widths[2];
        let maxpool = config.variant == Variant::MaxPool;
        let kernels = b.kernels;
        let (kernel, passes) = if maxpool {
            (&kernels.concat_pooled, 1)
        } else {
            (&kernels.concat_gather, enc.count)
        };
        for (c, out) in self.x.iter().enumerate() {
            let (s, n) = dec.range(c);
            for j in 0..passes {
                let (es, en) = enc.range(j);
                let params = ConcatParams {
                    e3: u(e3),
                    cols: u(n),
                    col_offset: u(s),
                    vi: u(dec.verts),
                    vp: u(enc.verts),
                    enc_start: u(es),
                    enc_cols: u(en),
                    // Identity xyz and pooled features are written once, by the first pass.
                    write_fixed: u32::from(j == 0),
                };
                let f = &encoded.features[j];
                let buffers = [
                    f,
                    &encoded.stats,
                    &self.pooled,
                    &self.resample,
                    &self.ident,
                    out,
                ];
                // concat.wgsl: 64 columns x 4 channels per workgroup.
                let groups = [u(n.div_ceil(COLS_PER_GROUP)), u((e3 + 3).div_ceil(4)), 1];
                b.push(kernel, "concat", params, &buffers, groups);
            }
        }
    }
}

/// Decoder: conv_k then SPAdaIN ResBlock k, three times, then the output convolution.
/// Returns the network output per decoder chunk.
fn decoder(
    b: &mut Builder,
    net: &GpuNetwork,
    config: &ModelConfig,
    dec: &Chunking,
    input: &DecoderInput,
) -> Slot {
    // Block input in p[1], output in p[0]; p[2] and p[3] hold the shortcut and the mid activation.
    let p = [
        &input.x,
        &b.slot("dec", dec, dec.width, COPY_DST),
        &b.slot("dec", dec, dec.width, COPY_DST),
        &b.slot("dec", dec, dec.width, COPY_DST),
    ];
    for k in 0..3 {
        b.matmul(dec, Matmul::new(&net.decoder[k], p[0], p[1]));
        // The max-pool variant's first block modulates without normalizing: no statistics needed.
        let normalize = !(config.variant == Variant::MaxPool && k == 0);
        let block = ResBlock {
            weights: &net.blocks[k],
            width: config.decoder_widths[k],
            normalize,
            ident: &input.ident,
        };
        block.record(b, dec, p);
    }
    let out = b.slot("output", dec, 3, wgpu::BufferUsages::COPY_SRC);
    let conv = Matmul::new(&net.decoder[3], p[0], &out);
    b.matmul(dec, conv.store(Store::Tanh2));
    out
}

/// One SPAdaIN ResBlock of the decoder.
struct ResBlock<'a> {
    weights: &'a GpuBlock,
    width: usize,
    normalize: bool,
    ident: &'a wgpu::Buffer,
}

impl ResBlock<'_> {
    /// `p[0] = conv2(spadain2(conv1(spadain1(p[1])))) + conv_res(spadain_res(p[1]))`,
    /// using p[2] (shortcut) and p[3] (mid activation) as scratch.
    fn record(&self, b: &mut Builder, dec: &Chunking, p: [&Slot; 4]) {
        let w = self.weights;
        let s_in = self.normalize.then(|| b.stats(dec, p[1], self.width));
        let shortcut = Matmul::new(&w.conv_res, p[1], p[2]);
        b.matmul(dec, shortcut.load(self.load(s_in.as_ref(), &w.spadain_res)));
        let conv1 = Matmul::new(&w.conv1, p[1], p[3]);
        b.matmul(dec, conv1.load(self.load(s_in.as_ref(), &w.spadain1)));
        let s_mid = self.normalize.then(|| b.stats(dec, p[3], self.width));
        let conv2 = Matmul::new(&w.conv2, p[3], p[0]).store(Store::Residual(p[2]));
        b.matmul(dec, conv2.load(self.load(s_mid.as_ref(), &w.spadain2)));
    }

    /// SPAdaIN + ReLU, normalizing with `stats` when the block has them.
    fn load<'a>(
        &'a self,
        stats: Option<&'a wgpu::Buffer>,
        modulation: &'a wgpu::Buffer,
    ) -> Load<'a> {
        match stats {
            Some(stats) => Load::SpadainRelu {
                stats,
                modulation,
                ident: self.ident,
            },
            None => Load::ModulateRelu {
                modulation,
                ident: self.ident,
            },
        }
    }
}

/// Where the output chunks are copied for mapping.
fn readback_buffer(device: &wgpu::Device, dec: &Chunking) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: (dec.total * 3 * 4) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}
