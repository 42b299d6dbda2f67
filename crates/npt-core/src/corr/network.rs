//! The correspondence network's parameters in typed form, shared by every engine.

use super::config::CorrConfig;
use crate::network::Conv;

/// `conv1..conv8` of `CorrNet`, each a 1x1 convolution with PyTorch's `[out, in]` weight layout, and
/// for corr-v2 the two convolutions on the pooled codes.
#[derive(Debug, Clone, PartialEq)]
pub struct CorrNetwork {
    pub config: CorrConfig,
    pub convs: [Conv; 8],
    /// `global4` (`w3 -> w4`, on `g1`) and `global6` (`w5 -> w6`, on `g2`): present exactly when the
    /// architecture is corr-v2 ([`Self::check`] holds the two together).
    pub globals: Option<[Conv; 2]>,
}

impl CorrNetwork {
    /// A network with seeded random weights (as [`crate::Network::random`]): for tests and benchmarks.
    pub fn random(config: CorrConfig, seed: u64) -> Self {
        let mut rng = npt_mesh::random::SplitMix64::new(seed);
        let result: Result<Self, std::convert::Infallible> =
            Self::build(config, |_, inp, out| Ok(Conv::random(&mut rng, inp, out)));
        match result {
            Ok(n) => n,
            Err(never) => match never {},
        }
    }

    /// The network with each convolution made by `conv(name, in, out)` (PyTorch module names, in
    /// state_dict order).
    pub(crate) fn build<E>(
        config: CorrConfig,
        mut conv: impl FnMut(&str, usize, usize) -> Result<Conv, E>,
    ) -> Result<Self, E> {
        let io = config.in_out();
        let mut c = |k: usize| conv(&format!("conv{}", k + 1), io[k].0, io[k].1);
        let convs = [c(0)?, c(1)?, c(2)?, c(3)?, c(4)?, c(5)?, c(6)?, c(7)?];
        let globals = match config.globals().as_slice() {
            [(n4, i4, o4), (n6, i6, o6)] => Some([conv(n4, *i4, *o4)?, conv(n6, *i6, *o6)?]),
            _ => None,
        };
        Ok(Self {
            config,
            convs,
            globals,
        })
    }

    /// Every convolution with its PyTorch module name, in state_dict order: `conv1..conv8`, then
    /// `global4`, `global6` where present.
    pub fn named_convs(&self) -> Vec<(String, &Conv)> {
        let globals = self.globals.iter().flatten();
        self.convs
            .iter()
            .enumerate()
            .map(|(k, c)| (format!("conv{}", k + 1), c))
            .chain(
                ["global4", "global6"]
                    .map(String::from)
                    .into_iter()
                    .zip(globals),
            )
            .collect()
    }

    /// Checks the config and every convolution's shape against it (the engines rely on both).
    pub fn check(&self) -> Result<(), String> {
        self.config.check()?;
        let expected = self.config.convs();
        let have = self.named_convs();
        if have.len() != expected.len() {
            return Err(format!(
                "{} has {} convolutions, the network holds {}",
                self.config.architecture,
                expected.len(),
                have.len()
            ));
        }
        for ((name, conv), (_, inp, out)) in have.into_iter().zip(expected) {
            conv.check(&name, inp, out)?;
        }
        Ok(())
    }
}
