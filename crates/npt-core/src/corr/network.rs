//! The correspondence network's parameters in typed form, shared by every engine.

use super::config::CorrConfig;
use crate::network::Conv;

/// `conv1..conv8` of `CorrNet`, each a 1x1 convolution with PyTorch's `[out, in]` weight layout.
#[derive(Debug, Clone, PartialEq)]
pub struct CorrNetwork {
    pub config: CorrConfig,
    pub convs: [Conv; 8],
}

impl CorrNetwork {
    /// A network with seeded random weights (as [`crate::Network::random`]): for tests and benchmarks.
    pub fn random(config: CorrConfig, seed: u64) -> Self {
        let mut rng = crate::resample::SplitMix64::new(seed);
        let result: Result<Self, std::convert::Infallible> =
            Self::build(config, |_, inp, out| Ok(Conv::random(&mut rng, inp, out)));
        match result {
            Ok(n) => n,
            Err(never) => match never {},
        }
    }

    /// The network with each convolution made by `conv(name, in, out)` (PyTorch module names).
    pub(crate) fn build<E>(
        config: CorrConfig,
        mut conv: impl FnMut(&str, usize, usize) -> Result<Conv, E>,
    ) -> Result<Self, E> {
        let io = config.in_out();
        let mut c = |k: usize| conv(&format!("conv{}", k + 1), io[k].0, io[k].1);
        let convs = [c(0)?, c(1)?, c(2)?, c(3)?, c(4)?, c(5)?, c(6)?, c(7)?];
        Ok(Self { config, convs })
    }

    /// Every convolution with its PyTorch module name, `conv1..conv8`.
    pub fn named_convs(&self) -> Vec<(String, &Conv)> {
        self.convs
            .iter()
            .enumerate()
            .map(|(k, c)| (format!("conv{}", k + 1), c))
            .collect()
    }

    /// Checks the config and every convolution's shape against it (the engines rely on both).
    pub fn check(&self) -> Result<(), String> {
        self.config.check()?;
        for ((name, conv), (inp, out)) in self.named_convs().into_iter().zip(self.config.in_out()) {
            conv.check(&name, inp, out)?;
        }
        Ok(())
    }
}
