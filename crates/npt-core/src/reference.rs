//! The CPU reference forward pass: plain loops in f64, written to be obviously right. It is the
//! oracle the fast backends are tested against, not a fast path.

use crate::backend::{check_inputs, Backend, BackendError};
use crate::config::Variant;
use crate::network::{Conv, Network, ResBlock, Spadain};
use crate::resample::{resample_map, DEFAULT_SEED};
use glam::Vec3;

/// Channel-major activation: `data[c * n + v]` (shared with the correspondence network's reference).
#[derive(Debug, Clone)]
pub(crate) struct Act {
    pub(crate) channels: usize,
    pub(crate) n: usize,
    pub(crate) data: Vec<f64>,
}

impl Act {
    pub(crate) fn from_points(p: &[Vec3]) -> Self {
        let n = p.len();
        let mut data = vec![0.0; 3 * n];
        for (v, q) in p.iter().enumerate() {
            for c in 0..3 {
                data[c * n + v] = f64::from(q[c]);
            }
        }
        Self {
            channels: 3,
            n,
            data,
        }
    }
    pub(crate) fn row(&self, c: usize) -> &[f64] {
        &self.data[c * self.n..(c + 1) * self.n]
    }
}

pub(crate) fn conv(c: &Conv, x: &Act) -> Act {
    assert_eq!(c.inp, x.channels, "conv input width");
    let n = x.n;
    let mut data = vec![0.0; c.out * n];
    for o in 0..c.out {
        let y = &mut data[o * n..(o + 1) * n];
        y.fill(f64::from(c.bias[o]));
        for i in 0..c.inp {
            let w = f64::from(c.weight[o * c.inp + i]);
            for (yv, xv) in y.iter_mut().zip(x.row(i)) {
                *yv += w * xv;
            }
        }
    }
    Act {
        channels: c.out,
        n,
        data,
    }
}

/// InstanceNorm1d without affine parameters: per channel over vertices, biased variance, eps 1e-5.
pub(crate) fn instance_norm(x: &mut Act) {
    let n = x.n as f64;
    for c in 0..x.channels {
        let row = &mut x.data[c * x.n..(c + 1) * x.n];
        let mean = row.iter().sum::<f64>() / n;
        let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        let rstd = 1.0 / (var + 1e-5).sqrt();
        row.iter_mut().for_each(|v| *v = (*v - mean) * rstd);
    }
}

pub(crate) fn relu(x: &mut Act) {
    x.data.iter_mut().for_each(|v| *v = v.max(0.0));
}

fn spadain(x: &Act, id: &Act, s: &Spadain, normalize: bool) -> Act {
    let mut y = x.clone();
    if normalize {
        instance_norm(&mut y);
    }
    let gamma = conv(&s.gamma, id);
    let beta = conv(&s.beta, id);
    for ((v, g), b) in y.data.iter_mut().zip(&gamma.data).zip(&beta.data) {
        *v = *v * g + b;
    }
    y
}

fn res_block(x: &Act, id: &Act, b: &ResBlock, normalize: bool) -> Act {
    let mut h = spadain(x, id, &b.spadain1, normalize);
    relu(&mut h);
    let h = conv(&b.conv1, &h);
    let mut h = spadain(&h, id, &b.spadain2, normalize);
    relu(&mut h);
    let mut out = conv(&b.conv2, &h);
    let mut r = spadain(x, id, &b.spadain_res, normalize);
    relu(&mut r);
    let r = conv(&b.conv_res, &r);
    out.data.iter_mut().zip(&r.data).for_each(|(o, r)| *o += r);
    out
}

/// Encoder features of one pose mesh, `[e3, Vp]`, after the last InstanceNorm and ReLU.
fn encode(net: &Network, pose: &[Vec3]) -> Act {
    let mut x = Act::from_points(pose);
    for c in &net.encoder {
        x = conv(c, &x);
        instance_norm(&mut x);
        relu(&mut x);
    }
    x
}

/// One forward pass in normalized space: `pose` and `identity` centred, output in the identity's order.
pub fn forward_one(net: &Network, identity: &[Vec3], pose: &[Vec3], seed: u64) -> Vec<Vec3> {
    let f = encode(net, pose);
    let vi = identity.len();
    let e3 = f.channels;
    let id = Act::from_points(identity);
    let mut y = Act {
        channels: e3 + 3,
        n: vi,
        data: vec![0.0; (e3 + 3) * vi],
    };
    match net.config.variant {
        Variant::InstanceNorm => {
            let map = resample_map(pose.len(), vi, seed);
            for c in 0..e3 {
                for v in 0..vi {
                    let src = map.as_ref().map_or(v, |m| m[v] as usize);
                    y.data[c * vi + v] = f.data[c * f.n + src];
                }
            }
        }
        Variant::MaxPool => {
            for c in 0..e3 {
                let m = f.row(c).iter().copied().fold(f64::NEG_INFINITY, f64::max);
                y.data[c * vi..(c + 1) * vi].fill(m);
            }
        }
    }
    y.data[e3 * vi..].copy_from_slice(&id.data);

    let skip_first_norm = net.config.variant == Variant::MaxPool;
    let mut x = y;
    for k in 0..3 {
        x = conv(&net.decoder[k], &x);
        x = res_block(&x, &id, &net.blocks[k], !(k == 0 && skip_first_norm));
    }
    let out = conv(&net.decoder[3], &x);
    (0..vi)
        .map(|v| {
            Vec3::new(
                (2.0 * out.data[v].tanh()) as f32,
                (2.0 * out.data[vi + v].tanh()) as f32,
                (2.0 * out.data[2 * vi + v].tanh()) as f32,
            )
        })
        .collect()
}

/// The reference as a [`Backend`].
pub struct CpuReference {
    pub network: Network,
    pub seed: u64,
}

impl CpuReference {
    pub fn new(network: Network) -> Self {
        Self {
            network,
            seed: DEFAULT_SEED,
        }
    }
}

impl Backend for CpuReference {
    fn describe(&self) -> String {
        "cpu-reference (f64 loops)".into()
    }

    fn forward(
        &mut self,
        identity: &[Vec3],
        poses: &[&[Vec3]],
    ) -> Result<Vec<Vec<Vec3>>, BackendError> {
        check_inputs(identity, poses)?;
        Ok(poses
            .iter()
            .map(|p| forward_one(&self.network, identity, p, self.seed))
            .collect())
    }
}
