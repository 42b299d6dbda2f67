//! The correspondence network's f64 reference forward pass, written as `CorrNet.forward` reads, global
//! vectors and concatenations included: the oracle the fast engines are tested against. It shares
//! its convolution, InstanceNorm and ReLU with the NPT reference ([`crate::reference`]).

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

/// `[local, g]` with `g = max_v feat` repeated at every vertex.
fn with_global(local: &Act, feat: &Act) -> Act {
    let n = local.n;
    let mut data = Vec::with_capacity((local.channels + feat.channels) * n);
    data.extend_from_slice(&local.data);
    for c in 0..feat.channels {
        let g = feat
            .row(c)
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        data.extend(std::iter::repeat_n(g, n));
    }
    Act {
        channels: local.channels + feat.channels,
        n,
        data,
    }
}

/// Canonical coordinates of one mesh (network frame), in its vertex order.
pub fn canonical_one(net: &CorrNetwork, mesh: &[Vec3]) -> Vec<Vec3> {
    let c = &net.convs;
    let x = Act::from_points(mesh);
    let f1 = block(&c[0], &x);
    let f2 = block(&c[1], &f1);
    let f3 = block(&c[2], &f2);
    let f4 = block(&c[3], &with_global(&f2, &f3));
    let f5 = block(&c[4], &f4);
    let f6 = block(&c[5], &with_global(&f4, &f5));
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
        Ok(meshes
            .iter()
            .map(|m| canonical_one(&self.network, m))
            .collect())
    }
}
