//! The correspondence network's f64 reference forward pass, written as `CorrNet.forward` reads, global
//! vectors, concatenations (corr-v1) and post-norm pooled biases (corr-v2) included: the oracle the
//! fast engines are tested against. It shares its convolution, InstanceNorm and ReLU with the NPT
//! reference ([`crate::reference`]).

use super::backend::{check_meshes, CorrBackend};
use super::network::CorrNetwork;
use crate::backend::BackendError;
use crate::network::Conv;
use crate::reference::{conv, instance_norm, relu, Act};
use glam::Vec3;

/// `relu(IN(conv x))`.
fn block(c: &Conv, x: &Act) -> Act {
    let mut y = conv(c, x);
    instance_norm(&mut y);
    relu(&mut y);
    y
}

/// `max_v feat`, one value per channel.
fn pool(feat: &Act) -> Vec<f64> {
    (0..feat.channels)
        .map(|c| {
            feat.row(c)
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect()
}

/// `[local, g]` with `g = max_v feat` repeated at every vertex (corr-v1).
fn with_global(local: &Act, feat: &Act) -> Act {
    let n = local.n;
    let mut data = Vec::with_capacity((local.channels + feat.channels) * n);
    data.extend_from_slice(&local.data);
    for g in pool(feat) {
        data.extend(std::iter::repeat_n(g, n));
    }
    Act {
        channels: local.channels + feat.channels,
        n,
        data,
    }
}

/// `relu(IN(conv x) + global(max_v feat))` (corr-v2): the pooled code, through the per-mesh
/// convolution `global`, added to every vertex after the norm.
fn block_with_bias(c: &Conv, x: &Act, global: &Conv, feat: &Act) -> Act {
    let g = pool(feat);
    let mut y = conv(c, x);
    instance_norm(&mut y);
    for o in 0..y.channels {
        let w = &global.weight[o * global.inp..(o + 1) * global.inp];
        let beta = f64::from(global.bias[o])
            + w.iter()
                .zip(&g)
                .map(|(&w, &g)| f64::from(w) * g)
                .sum::<f64>();
        y.data[o * y.n..(o + 1) * y.n]
            .iter_mut()
            .for_each(|v| *v += beta);
    }
    relu(&mut y);
    y
}

/// Canonical coordinates of one mesh (network frame), in its vertex order. The network must pass
/// [`CorrNetwork::check`] (a corr-v2 network without its global convolutions panics).
pub fn canonical_one(net: &CorrNetwork, mesh: &[Vec3]) -> Vec<Vec3> {
    let c = &net.convs;
    let x = Act::from_points(mesh);
    let f1 = block(&c[0], &x);
    let f2 = block(&c[1], &f1);
    let f3 = block(&c[2], &f2);
    let (f4, f6);
    if net.config.architecture.pooled_after_norm() {
        let g = net
            .globals
            .as_ref()
            .expect("a corr-v2 network holds global4 and global6");
        f4 = block_with_bias(&c[3], &f2, &g[0], &f3);
        let f5 = block(&c[4], &f4);
        f6 = block_with_bias(&c[5], &f4, &g[1], &f5);
    } else {
        f4 = block(&c[3], &with_global(&f2, &f3));
        let f5 = block(&c[4], &f4);
        f6 = block(&c[5], &with_global(&f4, &f5));
    }
    let f7 = block(&c[6], &f6);
    let out = conv(&c[7], &f7);
    let n = out.n;
    (0..n)
        .map(|v| {
            Vec3::new(
                out.data[v] as f32,
                out.data[n + v] as f32,
                out.data[2 * n + v] as f32,
            )
        })
        .collect()
}

/// The reference as a [`CorrBackend`].
pub struct CorrReference {
    pub network: CorrNetwork,
}

impl CorrReference {
    pub fn new(network: CorrNetwork) -> Self {
        Self { network }
    }
}

impl CorrBackend for CorrReference {
    fn describe(&self) -> String {
        "cpu-reference (f64 loops)".into()
    }

    fn canonical(&mut self, meshes: &[&[Vec3]]) -> Result<Vec<Vec<Vec3>>, BackendError> {
        check_meshes(meshes)?;
        // `canonical_one` relies on the shapes (a corr-v2 network needs its global convolutions).
        self.network.check().map_err(|e| {
            BackendError::Device(format!("network parameters do not match its config: {e}"))
        })?;
        Ok(meshes
            .iter()
            .map(|m| canonical_one(&self.network, m))
            .collect())
    }
}
