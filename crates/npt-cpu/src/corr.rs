//! The correspondence network ([`npt_core::corr`], `corr-v1` and `corr-v2`) on the CPU: the NPT
//! engine's chunked, channel-major pipeline (single-threaded GEMM per vertex chunk, InstanceNorm +
//! ReLU fused into the next GEMM's prologue, statistics while the chunk is in cache, per-chunk
//! moments merged in order).
//!
//! What runs is what can change the output. Every convolution but the last feeds an InstanceNorm,
//! which removes per-channel constants, so the biases of `conv1..conv7` are skipped in both
//! architectures.
//!
//! **corr-v1.** The pooled vectors are skipped too. `g1` and `g2` are the same at every vertex, so
//! `conv4 [f2, g1] = W[:, :w2] f2 + (W[:, w2:] g1 + b)` is `W[:, :w2] f2` plus a constant that the
//! InstanceNorm cancels (likewise `conv6`), and `conv3` and `conv5`, which only feed the pooled
//! vectors, are never needed. Per mesh, five passes:
//!
//! 1. `a <- conv2(relu(IN(conv1 x)))`: conv1 with its statistics in closed form (the pose's 3x3
//!    covariance, as the NPT encoder), evaluated in the prologue;
//! 2. `b <- conv4_local(relu(IN(a)))`; 3. `a <- conv6_local(relu(IN(b)))`; 4. `b <- conv7(relu(IN(a)))`;
//! 5. output `conv8(relu(IN(b)))`, with conv8's bias.
//!
//! **corr-v2.** `f4 = relu(IN(conv4 f2) + global4 g1)` (likewise `f6`): the same five passes, with
//! `conv3` (`conv5`) run in pass 2 (3) on the very normalized input chunk that `conv4` (`conv6`)
//! reads, into scratch, never stored. Two identities make that enough:
//!
//! - `max_v relu((y - mean) * rstd) = relu((max_v y - mean) * rstd)` since `rstd > 0`: the pooled
//!   code `g1` needs only the per-channel maximum and moments of conv3's raw output, which are
//!   merged across chunks like any statistics;
//! - `relu((x - mean) * rstd + beta) = relu((x - (mean - beta / rstd)) * rstd)`: the post-norm bias
//!   `beta = global4 g1` (one matrix-vector product per mesh, with global4's bias, which does not
//!   cancel) becomes a shift of conv4's normalization mean, so the fused `norm_relu` prologue of
//!   the passes that read `f4` is unchanged.

use crate::engine::{
    chunks2, fold_conv1_norm, matmul, merged, thread_pool, threads_label, Chunks, Workspace,
};
use crate::kernels::{lin3, norm_relu, Lin3};
use crate::packed::Dense;
use crate::stats::{Moments, Norm, EPS};
use crate::{CpuError, CpuOptions};
use glam::Vec3;
use npt_core::corr::{check_meshes, CorrBackend, CorrNetwork};
use npt_core::network::Conv;
use npt_core::BackendError;

/// The network rearranged for the pipeline: GEMM operands without biases (all cancel but conv8's
/// and the global convolutions'), `conv4`/`conv6` restricted to their per-vertex input columns.
struct CorrPacked {
    /// conv1's weights, its bias dropped.
    conv1: Lin3,
    /// conv2, conv4 (local columns), conv6 (local columns), conv7, conv8.
    dense: [Dense; 5],
    out_bias: Vec<f32>,
    /// Output widths of `dense` after conv1's (`w1, w2, w4, w6, w7, 3`).
    widths: [usize; 6],
    /// corr-v2's pooled codes; `None` in corr-v1, where they cancel.
    pooled: Option<[PooledBias; 2]>,
    /// Channels of the widest activation, stored or only in scratch.
    widest: usize,
}

/// How one pooled code enters corr-v2: `conv` makes the feature that is max-pooled (conv3, conv5;
/// bias dropped, it cancels under the norm), `global` turns the code into the bias after the norm
/// of the layer beside it (global4, global6; bias kept).
struct PooledBias {
    conv: Dense,
    global: Conv,
}

/// The first `inp` input columns of `c`, read in place from its `[out, c.inp]` weights.
fn leading_columns(c: &Conv, inp: usize) -> Dense {
    Dense {
        inp,
        out: c.out,
        stride: c.inp,
        weight: c.weight.clone(),
    }
}

impl CorrPacked {
    fn new(net: &CorrNetwork) -> Result<Self, CpuError> {
        // Every shape is checked here, so the raw-pointer GEMM calls later rely only on widths.
        net.check().map_err(CpuError::Shape)?;
        let [w1, w2, _, w4, _, w6, w7] = net.config.widths;
        let c = &net.convs;
        let pooled = net.globals.as_ref().map(|[g4, g6]| {
            [(&c[2], g4), (&c[4], g6)].map(|(conv, global)| PooledBias {
                conv: Dense::new(conv),
                global: global.clone(),
            })
        });
        Ok(Self {
            conv1: Lin3::from_rows(&c[0].weight, 3, &vec![0.0; w1]),
            dense: [
                Dense::new(&c[1]),
                leading_columns(&c[3], w2),
                leading_columns(&c[5], w4),
                Dense::new(&c[6]),
                Dense::new(&c[7]),
            ],
            out_bias: c[7].bias.clone(),
            widths: [w1, w2, w4, w6, w7, 3],
            pooled,
            widest: net.config.max_width().max(3),
        })
    }
}

/// The native CPU engine of the correspondence network.
pub struct CpuCorrEngine {
    packed: CorrPacked,
    pool: rayon::ThreadPool,
    threads: usize,
    chunk_rows: usize,
    ws: Workspace,
}

impl CpuCorrEngine {
    /// `opts.resample_seed` is not used (the network has one input mesh).
    pub fn new(network: &CorrNetwork, opts: CpuOptions) -> Result<Self, CpuError> {
        let packed = CorrPacked::new(network)?;
        let (pool, threads) = thread_pool(&opts)?;
        Ok(Self {
            packed,
            pool,
            threads,
            chunk_rows: opts.chunk_rows,
            ws: Workspace::default(),
        })
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    /// One mesh (already checked), on the pool.
    fn mesh(&mut self, mesh: &[Vec3]) -> Vec<Vec3> {
        let p = &self.packed;
        let [w1, w2, w4, w6, w7, _] = p.widths;
        let ch = Chunks::new(mesh.len(), self.chunk_rows, self.threads);
        // conv3/conv5 (corr-v2) live only in scratch, so they widen the scratch, not what is stored.
        let stored = w2.max(w4).max(w6).max(w7);
        self.ws.reserve(
            ch.count * ch.size * stored,
            ch.size * p.widest,
            self.threads,
        );
        let region = ch.size * stored;
        let ws = &mut self.ws;
        self.pool.install(|| {
            // 1. conv2 of relu(IN(conv1 x)) into `a`.
            let (centred, lin1) = fold_conv1_norm(&p.conv1, mesh);
            let pts = centred.view();
            let conv2 = &p.dense[0];
            let m = chunks2(ws, ch, region, |k, a, _, s| {
                let (start, rows) = ch.range(k);
                let x = &mut s.s1[..w1 * rows];
                lin3(pts.range(start, rows), &lin1, true, x);
                matmul(a, x, rows, conv2, false);
                Moments::of(a, rows, w2, false)
            });
            // 2.-4. conv4, conv6, conv7 of relu(IN(previous)), alternating between `a` and `b`;
            // in corr-v2 with conv3 / conv5 beside conv4 / conv6 for the pooled codes.
            let mut norm = merged(&m, w2).norm();
            match &p.pooled {
                None => {
                    for (layer, from_a) in [(1, true), (2, false), (3, true)] {
                        norm = hidden(ws, ch, region, &p.dense[layer], &norm, from_a);
                    }
                }
                Some([g1, g2]) => {
                    norm = hidden_pooled(ws, ch, region, &p.dense[1], g1, &norm, true);
                    norm = hidden_pooled(ws, ch, region, &p.dense[2], g2, &norm, false);
                    norm = hidden(ws, ch, region, &p.dense[3], &norm, true);
                }
            }
            // 5. conv8 of relu(IN(b)), with its bias: the output.
            let conv8 = &p.dense[4];
            chunks2(ws, ch, region, |k, _, b, s| {
                let (_, rows) = ch.range(k);
                let x = &mut s.s1[..w7 * rows];
                norm_relu(&b[..w7 * rows], rows, &norm.mean, &norm.rstd, x);
                let y = &mut s.s2[..3 * rows];
                for (row, &bias) in y.chunks_exact_mut(rows).zip(&p.out_bias) {
                    row.fill(bias);
                }
                matmul(y, x, rows, conv8, true);
                let (u, rest) = y.split_at(rows);
                let (v, w) = rest.split_at(rows);
                (0..rows)
                    .map(|r| Vec3::new(u[r], v[r], w[r]))
                    .collect::<Vec<_>>()
            })
            .concat()
        })
    }
}

/// `dst <- conv(relu(IN(src)))` over every chunk (`src` is `a` when `from_a`, `dst` the other),
/// returning the normalization of the result.
fn hidden(
    ws: &mut Workspace,
    ch: Chunks,
    region: usize,
    conv: &Dense,
    norm: &Norm,
    from_a: bool,
) -> Norm {
    let m = chunks2(ws, ch, region, |k, a, b, s| {
        let (_, rows) = ch.range(k);
        let (src, dst) = if from_a { (a, b) } else { (b, a) };
        let x = &mut s.s1[..conv.inp * rows];
        norm_relu(&src[..conv.inp * rows], rows, &norm.mean, &norm.rstd, x);
        matmul(dst, x, rows, conv, false);
        Moments::of(dst, rows, conv.out, false)
    });
    merged(&m, conv.out).norm()
}

/// corr-v2's [`hidden`]: `dst <- conv(relu(IN(src)))`, and from the same normalized chunk the
/// pooled feature `pooled.conv` into scratch, of which only moments and maxima are kept. Returns
/// the normalization of `dst` with the bias `pooled.global(g)` after it folded into its mean.
fn hidden_pooled(
    ws: &mut Workspace,
    ch: Chunks,
    region: usize,
    conv: &Dense,
    pooled: &PooledBias,
    norm: &Norm,
    from_a: bool,
) -> Norm {
    let feat = &pooled.conv;
    let parts = chunks2(ws, ch, region, |k, a, b, s| {
        let (_, rows) = ch.range(k);
        let (src, dst) = if from_a { (a, b) } else { (b, a) };
        let x = &mut s.s1[..conv.inp * rows];
        norm_relu(&src[..conv.inp * rows], rows, &norm.mean, &norm.rstd, x);
        matmul(dst, x, rows, conv, false);
        let y = &mut s.s2[..feat.out * rows];
        matmul(y, x, rows, feat, false);
        (
            Moments::of(dst, rows, conv.out, false),
            Moments::of(y, rows, feat.out, true),
        )
    });
    let (m, mf): (Vec<Moments>, Vec<Moments>) = parts.into_iter().unzip();
    let code = pooled_code(&merged(&mf, feat.out));
    shifted_norm(&merged(&m, conv.out), &bias_of(&pooled.global, &code))
}

/// `1 / sqrt(var + eps)` per channel, in f64 (as [`Moments::norm`]).
fn rstd(m: &Moments) -> impl Iterator<Item = f64> + '_ {
    let n = m.n.max(1) as f64;
    m.m2.iter().map(move |&m2| 1.0 / (m2 / n + EPS).sqrt())
}

/// `max_v relu(IN(y))` per channel from the moments and maxima of `y`: `relu((max - mean) * rstd)`,
/// since normalizing with a positive `rstd` and ReLU are both monotonic.
fn pooled_code(m: &Moments) -> Vec<f64> {
    m.max
        .iter()
        .zip(&m.mean)
        .zip(rstd(m))
        .map(|((&max, &mean), rstd)| ((f64::from(max) - mean) * rstd).max(0.0))
        .collect()
}

/// `global(code)`: the per-mesh bias after the norm, `W code + b`, in f64.
fn bias_of(global: &Conv, code: &[f64]) -> Vec<f64> {
    global
        .weight
        .chunks_exact(global.inp)
        .zip(&global.bias)
        .map(|(row, &b)| {
            let dot: f64 = row.iter().zip(code).map(|(&w, &g)| f64::from(w) * g).sum();
            f64::from(b) + dot
        })
        .collect()
}

/// The normalization of `m` followed by `+ beta`: `(x - mean) * rstd + beta` is
/// `(x - (mean - beta / rstd)) * rstd`, so the bias moves the mean and the prologue stays `norm_relu`.
fn shifted_norm(m: &Moments, beta: &[f64]) -> Norm {
    let (mean, rstd): (Vec<f32>, Vec<f32>) = m
        .mean
        .iter()
        .zip(rstd(m))
        .zip(beta)
        .map(|((&mean, rstd), &beta)| ((mean - beta / rstd) as f32, rstd as f32))
        .unzip();
    Norm { mean, rstd }
}

impl CorrBackend for CpuCorrEngine {
    fn describe(&self) -> String {
        format!(
            "cpu: native f32 GEMM ({}), {}",
            crate::isa_name(),
            threads_label(self.threads)
        )
    }

    fn canonical(&mut self, meshes: &[&[Vec3]]) -> Result<Vec<Vec<Vec3>>, BackendError> {
        check_meshes(meshes)?;
        Ok(meshes.iter().map(|m| self.mesh(m)).collect())
    }
}
