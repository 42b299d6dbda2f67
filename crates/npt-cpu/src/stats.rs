//! InstanceNorm statistics gathered chunk by chunk and merged in chunk order, so results do not
//! depend on how the thread pool scheduled the chunks.

use crate::kernels::channel_moments;

/// InstanceNorm epsilon of the reference (PyTorch's default).
pub const EPS: f64 = 1e-5;

/// Count, mean and sum of squared deviations per channel (the form Chan et al.'s merge needs).
#[derive(Debug, Clone)]
pub struct Moments {
    pub n: usize,
    pub mean: Vec<f64>,
    pub m2: Vec<f64>,
    /// Per-channel maximum, empty unless asked for (the max-pool variant's encoder output).
    pub max: Vec<f32>,
}

impl Moments {
    /// Moments of the channel-major `[width, rows]` chunk `x`.
    pub fn of(x: &[f32], rows: usize, width: usize, with_max: bool) -> Self {
        let mut mean = vec![0.0; width];
        let mut m2 = vec![0.0; width];
        let mut max = if with_max {
            vec![f32::NEG_INFINITY; width]
        } else {
            Vec::new()
        };
        channel_moments(&x[..rows * width], rows, &mut mean, &mut m2, &mut max);
        Self {
            n: rows,
            mean,
            m2,
            max,
        }
    }

    /// Merges partial moments in order (Chan, Golub and LeVeque's pairwise update).
    pub fn merge(parts: &[Moments]) -> Option<Moments> {
        let mut it = parts.iter();
        let mut acc = it.next()?.clone();
        for p in it {
            if p.n == 0 {
                continue;
            }
            let (na, nb) = (acc.n as f64, p.n as f64);
            let n = na + nb;
            for j in 0..acc.mean.len() {
                let delta = p.mean[j] - acc.mean[j];
                acc.mean[j] += delta * nb / n;
                acc.m2[j] += p.m2[j] + delta * delta * na * nb / n;
            }
            for (a, &b) in acc.max.iter_mut().zip(&p.max) {
                *a = a.max(b);
            }
            acc.n += p.n;
        }
        Some(acc)
    }

    pub fn norm(&self) -> Norm {
        let n = self.n.max(1) as f64;
        Norm {
            mean: self.mean.iter().map(|&m| m as f32).collect(),
            rstd: self
                .m2
                .iter()
                .map(|&m2| (1.0 / (m2 / n + EPS).sqrt()) as f32)
                .collect(),
        }
    }
}

/// What a prologue needs to normalize: `(x - mean) * rstd`.
#[derive(Debug, Clone)]
pub struct Norm {
    pub mean: Vec<f32>,
    pub rstd: Vec<f32>,
}

impl Norm {
    /// Leaves values unchanged: for the SPAdaIN layers the max-pool variant does not normalize.
    pub fn identity(width: usize) -> Self {
        Self {
            mean: vec![0.0; width],
            rstd: vec![1.0; width],
        }
    }
}
