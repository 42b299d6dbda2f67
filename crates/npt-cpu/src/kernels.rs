//! Element-wise passes over channel-major chunks (`[C, rows]`: channel c's values for the chunk's
//! vertices are contiguous): the prologues that feed a matrix product (InstanceNorm + ReLU,
//! SPAdaIN + ReLU with gamma/beta computed on the fly) and the statistics taken after one.
//!
//! The crate is built for baseline x86-64, where LLVM would only emit SSE2 for these loops; each
//! kernel is therefore compiled three times (AVX-512, AVX2+FMA, baseline) and picked at run time.

/// xyz of a run of vertices, one array per coordinate so that every kernel loops over contiguous
/// vertices with the per-channel weights as scalars.
#[derive(Debug, Clone, Copy)]
pub struct Xyz<'a> {
    pub x: &'a [f32],
    pub y: &'a [f32],
    pub z: &'a [f32],
}

impl<'a> Xyz<'a> {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn range(&self, start: usize, rows: usize) -> Xyz<'a> {
        Xyz {
            x: &self.x[start..start + rows],
            y: &self.y[start..start + rows],
            z: &self.z[start..start + rows],
        }
    }
}

/// Owned [`Xyz`].
#[derive(Debug, Clone, Default)]
pub struct XyzBuf {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
}

impl XyzBuf {
    pub fn from_points(p: impl Iterator<Item = [f32; 3]>) -> Self {
        let mut b = Self::default();
        for [x, y, z] in p {
            b.x.push(x);
            b.y.push(y);
            b.z.push(z);
        }
        b
    }

    pub fn point(&self, i: usize) -> [f32; 3] {
        [self.x[i], self.y[i], self.z[i]]
    }

    pub fn view(&self) -> Xyz<'_> {
        Xyz {
            x: &self.x,
            y: &self.y,
            z: &self.z,
        }
    }
}

/// A 1x1 convolution from xyz to C channels, split per input coordinate:
/// `y[c] = x[c] * p.x + y[c] * p.y + z[c] * p.z + b[c]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Lin3 {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
    pub b: Vec<f32>,
}

impl Lin3 {
    /// From rows of `stride` weights whose first three are the xyz weights, and a bias per row.
    pub fn from_rows(weight: &[f32], stride: usize, bias: &[f32]) -> Self {
        // `chunks`, not `chunks_exact`: a view starting mid-row leaves a short last row.
        let col = |k: usize| weight.chunks(stride).map(|r| r[k]).collect();
        Self {
            x: col(0),
            y: col(1),
            z: col(2),
            b: bias.to_vec(),
        }
    }

    pub fn width(&self) -> usize {
        self.b.len()
    }
}

/// Instruction-set levels the element-wise kernels are compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    Baseline,
    Avx2,
    Avx512,
}

/// Caps the level the kernels use (`avx512`, `avx2`, `baseline`), to test the fallbacks on a
/// machine that has more. Read once per process.
pub const MAX_ISA_ENV: &str = "NPT_CPU_MAX_ISA";

/// The best level this CPU supports, within [`MAX_ISA_ENV`]'s cap.
pub fn isa() -> Isa {
    static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
    *ISA.get_or_init(|| {
        let cap = match std::env::var(MAX_ISA_ENV).as_deref() {
            Ok("baseline") => Isa::Baseline,
            Ok("avx2") => Isa::Avx2,
            _ => Isa::Avx512,
        };
        detected().min(cap)
    })
}

fn detected() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return Isa::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return Isa::Avx2;
        }
    }
    Isa::Baseline
}

/// Compiles `$body` once per instruction set and dispatches at run time. The body is a plain
/// function marked `inline(always)`, so each wrapper inlines and vectorizes it under its features;
/// its const parameter `F` says whether [`madd`] may use fused multiply-add instructions.
macro_rules! multiversion {
    ($(#[$meta:meta])* pub fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        pub fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body<const F: bool>($($arg: $ty),*) $body

            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
                unsafe fn v4($($arg: $ty),*) {
                    body::<true>($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn v3($($arg: $ty),*) {
                    body::<true>($($arg),*)
                }
                match $crate::kernels::isa() {
                    // SAFETY: `isa` returns a level only when its features were detected.
                    $crate::kernels::Isa::Avx512 => return unsafe { v4($($arg),*) },
                    // SAFETY: as above.
                    $crate::kernels::Isa::Avx2 => return unsafe { v3($($arg),*) },
                    $crate::kernels::Isa::Baseline => {}
                }
            }
            body::<false>($($arg),*)
        }
    };
}

/// `a * b + c`, fused where the CPU has FMA (without it, `mul_add` would be a slow libm call).
#[inline(always)]
fn madd<const F: bool>(a: f32, b: f32, c: f32) -> f32 {
    if F {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

#[inline(always)]
fn relu(v: f32) -> f32 {
    // Written as a select so it vectorizes to a max without NaN fix-ups.
    if v > 0.0 {
        v
    } else {
        0.0
    }
}

multiversion! {
    /// `out[c, r] = f(lin(p_r)[c])`, `f` = ReLU when `clamp`, else identity.
    pub fn lin3(p: Xyz, lin: &Lin3, clamp: bool, out: &mut [f32]) {
        let n = p.len();
        let (px, py, pz) = (&p.x[..n], &p.y[..n], &p.z[..n]);
        for (c, o) in out.chunks_exact_mut(n).take(lin.width()).enumerate() {
            let (wx, wy, wz, wb) = (lin.x[c], lin.y[c], lin.z[c], lin.b[c]);
            for r in 0..n {
                let v = madd::<F>(wz, pz[r], madd::<F>(wy, py[r], madd::<F>(wx, px[r], wb)));
                o[r] = if clamp { relu(v) } else { v };
            }
        }
    }
}

multiversion! {
    /// InstanceNorm + ReLU: `out[c, r] = relu((x[c, r] - mean[c]) * rstd[c])` over `[C, rows]`.
    pub fn norm_relu(x: &[f32], rows: usize, mean: &[f32], rstd: &[f32], out: &mut [f32]) {
        if rows == 0 {
            return;
        }
        let it = x.chunks_exact(rows).zip(out.chunks_exact_mut(rows));
        for ((xr, o), (&m, &s)) in it.zip(mean.iter().zip(rstd)) {
            for (o, &v) in o.iter_mut().zip(xr) {
                *o = relu((v - m) * s);
            }
        }
    }
}

multiversion! {
    /// [`norm_relu`] in place.
    pub fn norm_relu_in_place(x: &mut [f32], rows: usize, mean: &[f32], rstd: &[f32]) {
        if rows == 0 {
            return;
        }
        for (xr, (&m, &s)) in x.chunks_exact_mut(rows).zip(mean.iter().zip(rstd)) {
            for v in xr {
                *v = relu((*v - m) * s);
            }
        }
    }
}

multiversion! {
    /// SPAdaIN + ReLU over `[C, rows]`: `out[c, r] = relu((x[c, r] - mean[c]) * rstd[c] *
    /// gamma(id_r)[c] + beta(id_r)[c])`, gamma and beta evaluated per element so no `[V, C]`
    /// tensor of them exists.
    pub fn spadain_relu(
        x: &[f32],
        id: Xyz,
        mean: &[f32],
        rstd: &[f32],
        gamma: &Lin3,
        beta: &Lin3,
        out: &mut [f32],
    ) {
        let n = id.len();
        if n == 0 {
            return;
        }
        let (px, py, pz) = (&id.x[..n], &id.y[..n], &id.z[..n]);
        let c = mean.len();
        let it = x.chunks_exact(n).zip(out.chunks_exact_mut(n)).take(c);
        for (j, (xr, o)) in it.enumerate() {
            let (m, s) = (mean[j], rstd[j]);
            // rstd folded into gamma's weights: one multiply per element fewer.
            let (gx, gy, gz, gb) = (s * gamma.x[j], s * gamma.y[j], s * gamma.z[j], s * gamma.b[j]);
            let (bx, by, bz, bb) = (beta.x[j], beta.y[j], beta.z[j], beta.b[j]);
            for r in 0..n {
                let g = madd::<F>(gz, pz[r], madd::<F>(gy, py[r], madd::<F>(gx, px[r], gb)));
                let b = madd::<F>(bz, pz[r], madd::<F>(by, py[r], madd::<F>(bx, px[r], bb)));
                o[r] = relu(madd::<F>(xr[r] - m, g, b));
            }
        }
    }
}

/// Independent partial sums per lane (one AVX-512 vector), so the reductions vectorize without
/// reassociating.
const LANES: usize = 16;
/// Values summed in f32 lanes before the partial sums move to f64.
const BLOCK: usize = 1024;

#[inline(always)]
fn lane_sum(a: &[f32; LANES]) -> f64 {
    a.iter().map(|&v| f64::from(v)).sum()
}

multiversion! {
    /// Per channel of `[C, rows]`: mean, sum of squared deviations from it, and the maximum when
    /// `max` is not empty. Two passes over the chunk, which is in cache: the deviations are taken
    /// from the chunk's own mean, so f32 partial sums lose nothing to cancellation.
    pub fn channel_moments(
        x: &[f32],
        rows: usize,
        mean: &mut [f64],
        m2: &mut [f64],
        max: &mut [f32],
    ) {
        if rows == 0 {
            return;
        }
        let with_max = !max.is_empty();
        for (c, xr) in x.chunks_exact(rows).enumerate().take(mean.len()) {
            let mut total = 0.0f64;
            let mut am = [f32::NEG_INFINITY; LANES];
            // f32 lane sums are flushed to f64 every BLOCK values, so long chunks stay accurate.
            for part in xr.chunks(BLOCK) {
                let mut a1 = [0.0f32; LANES];
                let mut it = part.chunks_exact(LANES);
                // Fixed-size arrays and separate loops keep the lanes in one vector register.
                if with_max {
                    for blk in &mut it {
                        let Ok(blk) = <&[f32; LANES]>::try_from(blk) else { continue };
                        for l in 0..LANES {
                            a1[l] += blk[l];
                            am[l] = if blk[l] > am[l] { blk[l] } else { am[l] };
                        }
                    }
                } else {
                    for blk in &mut it {
                        let Ok(blk) = <&[f32; LANES]>::try_from(blk) else { continue };
                        for l in 0..LANES {
                            a1[l] += blk[l];
                        }
                    }
                }
                for (l, &v) in it.remainder().iter().enumerate() {
                    a1[l] += v;
                    am[l] = if v > am[l] { v } else { am[l] };
                }
                total += lane_sum(&a1);
            }
            let mu = total / rows as f64;
            let m = mu as f32;
            let mut dev = 0.0f64;
            for part in xr.chunks(BLOCK) {
                let mut a2 = [0.0f32; LANES];
                let mut it = part.chunks_exact(LANES);
                for blk in &mut it {
                    let Ok(blk) = <&[f32; LANES]>::try_from(blk) else { continue };
                    for l in 0..LANES {
                        let d = blk[l] - m;
                        a2[l] = madd::<F>(d, d, a2[l]);
                    }
                }
                for (l, &v) in it.remainder().iter().enumerate() {
                    let d = v - m;
                    a2[l] = madd::<F>(d, d, a2[l]);
                }
                dev += lane_sum(&a2);
            }
            // Deviations were taken from the rounded mean; correct for the difference exactly.
            let dm = mu - f64::from(m);
            mean[c] = mu;
            m2[c] = (dev - rows as f64 * dm * dm).max(0.0);
            if with_max {
                max[c] = am.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            }
        }
    }
}

/// The network output `2 * tanh(y)` from `[3, rows]`, one point per vertex.
pub fn tanh2(y: &[f32], rows: usize) -> impl Iterator<Item = glam::Vec3> + '_ {
    let (a, rest) = y.split_at(rows);
    let (b, c) = rest.split_at(rows);
    (0..rows).map(move |r| glam::Vec3::new(2.0 * a[r].tanh(), 2.0 * b[r].tanh(), 2.0 * c[r].tanh()))
}
