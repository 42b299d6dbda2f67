//! The forward pass: activations stored per chunk of vertices, channel-major inside a chunk
//! (`[C, rows]`), processed chunk by chunk on a thread pool.
//!
//! Each stage is one parallel pass over the chunks of a mesh. Inside a chunk the input is prepared
//! by an element-wise prologue (InstanceNorm + ReLU or SPAdaIN + ReLU) into a per-thread scratch,
//! multiplied by the weights with a single-threaded GEMM straight into the stored activation, and
//! summarised (per-channel moments) while still in cache. InstanceNorm needs the statistics of the
//! whole mesh before anything can be normalized, so a stage ends where statistics are needed;
//! per-chunk moments are merged in chunk order, which keeps results deterministic.
//!
//! Channel-major chunks make the GEMM's packed operand the chunk of activations (`inp x rows`,
//! 1/out of the work) rather than the weights, which are read in place.
//!
//! Stages per mesh (C = block width; `a`, `b` = the two stored activations):
//! 1. encoder conv2 of ReLU(IN(conv1(pose))): conv1 is evaluated in the prologue, its statistics
//!    come from the pose's 3x3 covariance, so the e1-wide layer is never stored;
//! 2. encoder conv3 of ReLU(IN(.)): only its moments (and maxima for the max-pool variant), plus
//!    the features in `b` when pose vertex i pairs with identity vertex i;
//! 3. decoder conv1 into `a`: seeded with bias + identity-xyz columns, plus the GEMM of the encoder
//!    features (when the vertex counts differ, the encoder is re-evaluated for the resampled pose
//!    vertices, so only xyz is gathered); the max-pool features are the same at every vertex and
//!    fold into the bias;
//! 4. per ResBlock: `a <- conv_res(SPAdaIN_res(a))`, `b <- conv1(SPAdaIN1(a))` from one read of `a`;
//!    then `a += conv2(SPAdaIN2(b))` and the next decoder conv of `a` into `b` (or the output).
//!
//! Convolutions run without their biases wherever InstanceNorm follows (see `packed`), so no pass
//! seeds outputs with biases; the residual add is the GEMM accumulating into the other branch.

use crate::kernels::{lin3, norm_relu, norm_relu_in_place, spadain_relu, tanh2, Lin3, Xyz, XyzBuf};
use crate::packed::{Block, Dense, Packed};
use crate::stats::{Moments, Norm, EPS};
use crate::CpuError;
use glam::Vec3;
use npt_core::backend::{check_inputs, Backend, BackendError};
use npt_core::config::Variant;
use npt_core::network::Network;
use npt_core::resample::{resample_map, DEFAULT_SEED};
use rayon::prelude::*;
use std::sync::Mutex;

/// Default upper bound on vertices per chunk: a 1027-wide chunk of 256 vertices is 1 MiB, about
/// one core's L2 here, and 256 is a multiple of the GEMM's 64-row register tile.
pub const DEFAULT_CHUNK_ROWS: usize = 256;

#[derive(Debug, Clone)]
pub struct CpuOptions {
    /// Worker threads; `None` uses every core the OS reports.
    pub threads: Option<usize>,
    /// Most vertices per chunk (at least 1). Chunks are evened out and never cross meshes.
    pub chunk_rows: usize,
    /// Seed of the pose-to-identity resampling map used when vertex counts differ.
    pub resample_seed: u64,
}

impl Default for CpuOptions {
    fn default() -> Self {
        Self {
            threads: None,
            chunk_rows: DEFAULT_CHUNK_ROWS,
            resample_seed: DEFAULT_SEED,
        }
    }
}

/// How one mesh's vertices are split: `count` chunks of `size` rows, the last possibly shorter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Chunks {
    rows: usize,
    pub(crate) size: usize,
    pub(crate) count: usize,
}

impl Chunks {
    pub(crate) fn new(rows: usize, max_size: usize, threads: usize) -> Self {
        let max_size = max_size.max(1);
        // A multiple of the thread count keeps every thread busy until the end of a stage.
        let count = (rows.div_ceil(max_size).div_ceil(threads) * threads).clamp(1, rows.max(1));
        let mut size = rows.div_ceil(count).max(1);
        // Rows in multiples of 16 (one vector) avoid masked GEMM tiles, where the count allows.
        let even = size.next_multiple_of(16);
        if size >= 64 && even <= max_size && rows.div_ceil(even) == count {
            size = even;
        }
        Self {
            rows,
            size,
            count: rows.div_ceil(size),
        }
    }

    pub(crate) fn range(&self, k: usize) -> (usize, usize) {
        let start = k * self.size;
        (start, self.size.min(self.rows - start))
    }
}

pub(crate) struct Scratch {
    pub(crate) s1: Vec<f32>,
    pub(crate) s2: Vec<f32>,
}

/// Buffers kept between calls so repeated forwards do not fault in fresh pages.
#[derive(Default)]
pub(crate) struct Workspace {
    a: Vec<f32>,
    b: Vec<f32>,
    /// One per pool thread, indexed by rayon's thread index; the lock is never contended.
    scratch: Vec<Mutex<Scratch>>,
}

impl Workspace {
    pub(crate) fn reserve(&mut self, stored: usize, scratch: usize, threads: usize) {
        for v in [&mut self.a, &mut self.b] {
            if v.len() < stored {
                v.resize(stored, 0.0);
            }
        }
        self.scratch.resize_with(threads, || {
            Mutex::new(Scratch {
                s1: Vec::new(),
                s2: Vec::new(),
            })
        });
        for s in &mut self.scratch {
            let s = s.get_mut().unwrap_or_else(|e| e.into_inner());
            for v in [&mut s.s1, &mut s.s2] {
                if v.len() < scratch {
                    v.resize(scratch, 0.0);
                }
            }
        }
    }
}

/// The native CPU backend: f32 GEMM with fused normalization, modulation and residuals.
pub struct CpuEngine {
    packed: Packed,
    pool: rayon::ThreadPool,
    threads: usize,
    chunk_rows: usize,
    seed: u64,
    ws: Workspace,
}

/// The engine's thread pool and its size, after checking the options.
pub(crate) fn thread_pool(opts: &CpuOptions) -> Result<(rayon::ThreadPool, usize), CpuError> {
    let threads = match opts.threads {
        Some(0) => return Err(CpuError::Options("threads must be at least 1".into())),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    if opts.chunk_rows == 0 {
        return Err(CpuError::Options("chunk_rows must be at least 1".into()));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("npt-cpu-{i}"))
        .build()?;
    Ok((pool, threads))
}

/// "N thread(s)", as the engines describe themselves.
pub(crate) fn threads_label(threads: usize) -> String {
    format!("{threads} thread{}", if threads == 1 { "" } else { "s" })
}

impl CpuEngine {
    pub fn new(network: &Network, opts: CpuOptions) -> Result<Self, CpuError> {
        let packed = Packed::new(network)?;
        let (pool, threads) = thread_pool(&opts)?;
        Ok(Self {
            packed,
            pool,
            threads,
            chunk_rows: opts.chunk_rows,
            seed: opts.resample_seed,
            ws: Workspace::default(),
        })
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Runs every pose against `identity`; inputs are centred, outputs in the identity's order.
    pub fn run(
        &mut self,
        identity: &[Vec3],
        poses: &[&[Vec3]],
    ) -> Result<Vec<Vec<Vec3>>, BackendError> {
        check_inputs(identity, poses)?;
        let vp = poses[0].len();
        let vi = identity.len();
        let w = self.packed.widths;
        let pc = Chunks::new(vp, self.chunk_rows, self.threads);
        let ic = Chunks::new(vi, self.chunk_rows, self.threads);
        let stored = (pc.count * pc.size).max(ic.count * ic.size) * w.stored;
        let scratch = pc.size.max(ic.size) * w.stored.max(w.e[0]);
        self.ws.reserve(stored, scratch, self.threads);
        let map = match self.packed.variant {
            Variant::InstanceNorm => resample_map(vp, vi, self.seed),
            Variant::MaxPool => None,
        };
        let id = XyzBuf::from_points(identity.iter().map(|p| p.to_array()));
        let pass = Pass {
            p: &self.packed,
            pc,
            ic,
            map: map.as_deref(),
            id: id.view(),
        };
        let ws = &mut self.ws;
        Ok(self
            .pool
            .install(|| poses.iter().map(|pose| pass.mesh(ws, pose)).collect()))
    }
}

impl Backend for CpuEngine {
    fn describe(&self) -> String {
        format!(
            "cpu: native f32 GEMM ({}), {}",
            crate::isa_name(),
            threads_label(self.threads)
        )
    }

    fn forward(
        &mut self,
        identity: &[Vec3],
        poses: &[&[Vec3]],
    ) -> Result<Vec<Vec<Vec3>>, BackendError> {
        self.run(identity, poses)
    }
}

/// `y[out, rows] (+)= W * x[inp, rows]` (accumulating when `acc`), both chunks channel-major with
/// contiguous channel rows.
pub(crate) fn matmul(y: &mut [f32], x: &[f32], rows: usize, w: &Dense, acc: bool) {
    if rows == 0 || w.out == 0 || w.inp == 0 {
        return;
    }
    // These guard the raw pointers below; widths are consistent by construction (Packed::new).
    assert!(y.len() >= rows * w.out, "matmul output too small");
    assert!(x.len() >= rows * w.inp, "matmul input too small");
    assert!(
        w.inp <= w.stride && w.weight.len() >= (w.out - 1) * w.stride + w.inp,
        "matmul weights"
    );
    // In gemm's terms: dst (rows x out) = lhs (rows x inp) * rhs (inp x out), with
    // dst(r, o) = y[o * rows + r], lhs(r, i) = x[i * rows + r], rhs(i, o) = weight[o * stride + i].
    // SAFETY: the asserts above keep every element of the three matrices inside their slices;
    // `y` is borrowed mutably, so it aliases neither input.
    unsafe {
        gemm::gemm(
            rows,
            w.out,
            w.inp,
            y.as_mut_ptr(),
            rows as isize,
            1,
            acc,
            x.as_ptr(),
            rows as isize,
            1,
            w.weight.as_ptr(),
            w.stride as isize,
            1,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Everything fixed for one call: the network, the chunking of both vertex spaces, the
/// resampling map (instance-norm variant with different vertex counts) and the identity's xyz.
struct Pass<'a> {
    p: &'a Packed,
    pc: Chunks,
    ic: Chunks,
    map: Option<&'a [u32]>,
    id: Xyz<'a>,
}

/// Locks the calling pool thread's scratch.
fn scratch(ws: &[Mutex<Scratch>]) -> std::sync::MutexGuard<'_, Scratch> {
    let i = rayon::current_thread_index().unwrap_or(0) % ws.len().max(1);
    ws[i].lock().unwrap_or_else(|e| e.into_inner())
}

/// Runs `f(chunk index, region of a, region of b, scratch)` over the chunks of one vertex space;
/// results come back in chunk order.
pub(crate) fn chunks2<R: Send>(
    ws: &mut Workspace,
    ch: Chunks,
    region: usize,
    f: impl Fn(usize, &mut [f32], &mut [f32], &mut Scratch) -> R + Sync,
) -> Vec<R> {
    let sc = &ws.scratch;
    ws.a.par_chunks_mut(region)
        .zip(ws.b.par_chunks_mut(region))
        .take(ch.count)
        .enumerate()
        .map(|(k, (a, b))| f(k, a, b, &mut scratch(sc)))
        .collect()
}

/// Merges per-chunk moments into the normalization they imply.
pub(crate) fn merged(parts: &[Moments], width: usize) -> Moments {
    Moments::merge(parts).unwrap_or(Moments {
        n: 0,
        mean: vec![0.0; width],
        m2: vec![0.0; width],
        max: Vec::new(),
    })
}

impl Pass<'_> {
    fn mesh(&self, ws: &mut Workspace, pose: &[Vec3]) -> Vec<Vec3> {
        let p = self.p;
        let w = p.widths;
        let [e1, e2, e3] = w.e;
        let (pc, ic) = (self.pc, self.ic);
        let pregion = pc.size * w.stored;
        let iregion = ic.size * w.stored;
        let maxpool = p.variant == Variant::MaxPool;
        // The encoder output is kept only where pose vertex i pairs with identity vertex i.
        let keep_features = !maxpool && self.map.is_none();

        // 1. encoder conv1 -> IN -> ReLU -> conv2, with conv1's statistics in closed form.
        let (centred, enc1) = self.encoder_conv1(pose);
        let pts = centred.view();
        let m2 = chunks2(ws, pc, pregion, |k, a, _, s| {
            let (start, rows) = pc.range(k);
            let x = &mut s.s1[..e1 * rows];
            lin3(pts.range(start, rows), &enc1, true, x);
            matmul(a, x, rows, &p.enc2, false);
            Moments::of(a, rows, e2, false)
        });
        let n2 = merged(&m2, e2).norm();

        // 2. IN -> ReLU -> conv3: statistics, maxima, and the features where they are reused.
        let m3 = chunks2(ws, pc, pregion, |k, a, b, s| {
            let (_, rows) = pc.range(k);
            let x = &mut s.s1[..e2 * rows];
            norm_relu(&a[..e2 * rows], rows, &n2.mean, &n2.rstd, x);
            let y = if keep_features { b } else { &mut s.s2[..] };
            matmul(y, x, rows, &p.enc3, false);
            Moments::of(y, rows, e3, maxpool)
        });
        let m3 = merged(&m3, e3);
        let n3 = m3.norm();

        // 3. decoder conv1 into `a`.
        let d1 = w.d[0];
        let id = self.id;
        let x_norm = if maxpool {
            // ReLU(IN(.)) is monotonic per channel, so it commutes with the max over vertices;
            // the pooled features are the same at every vertex and fold into conv1's bias.
            let pooled: Vec<f64> = (0..e3)
                .map(|c| (f64::from(m3.max[c] - n3.mean[c]) * f64::from(n3.rstd[c])).max(0.0))
                .collect();
            let f = &p.dec1_features;
            let mut lin: Lin3 = p.dec1_xyz.clone();
            for (o, b) in lin.b.iter_mut().enumerate() {
                let row = &f.weight[o * f.stride..o * f.stride + e3];
                let dot: f64 = row
                    .iter()
                    .zip(&pooled)
                    .map(|(&w, &x)| f64::from(w) * x)
                    .sum();
                *b = (f64::from(p.dec1_xyz.b[o]) + dot) as f32;
            }
            chunks2(ws, ic, iregion, |k, a, _, _| {
                let (start, rows) = ic.range(k);
                lin3(id.range(start, rows), &lin, false, &mut a[..d1 * rows]);
            });
            // The max-pool variant's first block modulates without normalizing.
            Norm::identity(d1)
        } else {
            let m = chunks2(ws, ic, iregion, |k, a, b, s| {
                let (start, rows) = ic.range(k);
                let ids = id.range(start, rows);
                let Scratch { s1, s2 } = s;
                let x: &[f32] = match self.map {
                    // Same chunking in both spaces: chunk k of the features is this chunk.
                    None => {
                        norm_relu(&b[..e3 * rows], rows, &n3.mean, &n3.rstd, s1);
                        s1
                    }
                    // Re-run the encoder on the resampled pose vertices (xyz is all that is
                    // gathered); the statistics are those of the whole pose mesh.
                    Some(map) => {
                        let g = XyzBuf::from_points(
                            map[start..start + rows]
                                .iter()
                                .map(|&m| centred.point(m as usize)),
                        );
                        lin3(g.view(), &enc1, true, &mut s2[..e1 * rows]);
                        matmul(s1, s2, rows, &p.enc2, false);
                        norm_relu_in_place(&mut s1[..e2 * rows], rows, &n2.mean, &n2.rstd);
                        matmul(s2, s1, rows, &p.enc3, false);
                        norm_relu_in_place(&mut s2[..e3 * rows], rows, &n3.mean, &n3.rstd);
                        s2
                    }
                };
                let y = &mut a[..d1 * rows];
                lin3(ids, &p.dec1_xyz, false, y);
                matmul(y, x, rows, &p.dec1_features, true);
                Moments::of(y, rows, d1, false)
            });
            merged(&m, d1).norm()
        };

        // 4. the three ResBlocks, each followed by the next decoder convolution.
        let mut norm = x_norm;
        let mut out = Vec::new();
        for k in 0..3 {
            let normalize = !(maxpool && k == 0);
            let (next, done) = self.block(ws, k, &norm, normalize);
            norm = next;
            out = done;
            std::mem::swap(&mut ws.a, &mut ws.b);
        }
        out
    }

    /// Centred pose xyz and `encoder.conv1` folded with its InstanceNorm (see [`fold_conv1_norm`]).
    fn encoder_conv1(&self, pose: &[Vec3]) -> (XyzBuf, Lin3) {
        fold_conv1_norm(&self.p.enc1, pose)
    }

    /// ResBlock `k` on the input in `a` (normalized by `xn`), followed by decoder conv `k + 2`.
    /// Returns the next block input's statistics (its data is left in `b`), or for the last block
    /// the network output.
    fn block(&self, ws: &mut Workspace, k: usize, xn: &Norm, normalize: bool) -> (Norm, Vec<Vec3>) {
        let blk: &Block = &self.p.blocks[k];
        let c = blk.width;
        let ic = self.ic;
        let id = self.id;
        let region = ic.size * self.p.widths.stored;

        // a <- conv_res(relu(SPAdaIN_res(x))), b <- conv1(relu(SPAdaIN1(x))), biases left out.
        let mh = chunks2(ws, ic, region, |j, a, b, s| {
            let (start, rows) = ic.range(j);
            let ids = id.range(start, rows);
            let x = &a[..c * rows];
            let (r_in, h_in) = (&mut s.s1[..c * rows], &mut s.s2[..c * rows]);
            let res = &blk.spadain_res;
            spadain_relu(x, ids, &xn.mean, &xn.rstd, &res.gamma, &res.beta, r_in);
            let m1 = &blk.spadain1;
            spadain_relu(x, ids, &xn.mean, &xn.rstd, &m1.gamma, &m1.beta, h_in);
            matmul(a, r_in, rows, &blk.conv_res, false);
            matmul(b, h_in, rows, &blk.conv1, false);
            normalize.then(|| Moments::of(b, rows, c, false))
        });
        let hn = if normalize {
            let parts: Vec<Moments> = mh.into_iter().flatten().collect();
            merged(&parts, c).norm()
        } else {
            // No normalization: conv1's bias, left out above, is subtracted back in as a mean.
            Norm {
                mean: blk.conv1_bias.iter().map(|&b| -b).collect(),
                rstd: vec![1.0; c],
            }
        };

        // a += conv2(relu(SPAdaIN2(h))): the block output; then the next convolution of it.
        let next: &Dense = &self.p.dec[k];
        let last = k == 2;
        let parts = chunks2(ws, ic, region, |j, a, b, s| {
            let (start, rows) = ic.range(j);
            let ids = id.range(start, rows);
            let h_in = &mut s.s1[..c * rows];
            let m2 = &blk.spadain2;
            spadain_relu(
                &b[..c * rows],
                ids,
                &hn.mean,
                &hn.rstd,
                &m2.gamma,
                &m2.beta,
                h_in,
            );
            matmul(a, h_in, rows, &blk.conv2, true);
            if last {
                let y = &mut s.s2[..3 * rows];
                for (row, &b) in y.chunks_exact_mut(rows).zip(&self.p.out_bias) {
                    row.fill(b);
                }
                matmul(y, &a[..c * rows], rows, next, true);
                (None, tanh2(y, rows).collect())
            } else {
                matmul(b, &a[..c * rows], rows, next, false);
                (Some(Moments::of(b, rows, next.out, false)), Vec::new())
            }
        });
        if last {
            let out = parts.into_iter().flat_map(|(_, o)| o).collect();
            (Norm::identity(0), out)
        } else {
            let m: Vec<Moments> = parts.into_iter().filter_map(|(m, _)| m).collect();
            (merged(&m, next.out).norm(), Vec::new())
        }
    }
}

/// Centred xyz of a mesh and a 3-input convolution folded with the InstanceNorm after it. Over the
/// mesh, the convolution is affine in xyz, so its per-channel mean is `w . mu + b` and its variance
/// `w^T Sigma w`; the normalized output is `rstd * w . (p - mu)`, evaluated on the fly (the bias
/// cancels).
pub(crate) fn fold_conv1_norm(conv1: &Lin3, pose: &[Vec3]) -> (XyzBuf, Lin3) {
    let n = pose.len() as f64;
    let mut mu = [0.0f64; 3];
    for q in pose {
        for (m, v) in mu.iter_mut().zip(q.to_array()) {
            *m += f64::from(v);
        }
    }
    mu.iter_mut().for_each(|m| *m /= n);
    let mut cov = [[0.0f64; 3]; 3];
    let centred = XyzBuf::from_points(pose.iter().map(|q| {
        let d = [
            f64::from(q.x) - mu[0],
            f64::from(q.y) - mu[1],
            f64::from(q.z) - mu[2],
        ];
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] += d[i] * d[j];
            }
        }
        [d[0] as f32, d[1] as f32, d[2] as f32]
    }));
    let mut lin = conv1.clone();
    for c in 0..lin.width() {
        let w = [
            f64::from(lin.x[c]),
            f64::from(lin.y[c]),
            f64::from(lin.z[c]),
        ];
        let mut var = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                var += w[i] * cov[i][j] * w[j];
            }
        }
        let rstd = 1.0 / (var / n + EPS).sqrt();
        lin.x[c] = (w[0] * rstd) as f32;
        lin.y[c] = (w[1] * rstd) as f32;
        lin.z[c] = (w[2] * rstd) as f32;
        lin.b[c] = 0.0;
    }
    (centred, lin)
}
