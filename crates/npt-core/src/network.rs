//! The network's parameters in typed form, shared by every backend.

use crate::config::ModelConfig;

/// A 1x1 convolution: `y[o, v] = bias[o] + sum_i weight[o * inp + i] * x[i, v]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Conv {
    pub inp: usize,
    pub out: usize,
    /// Row-major `[out, inp]` (PyTorch's `[out, in, 1]` without the kernel axis).
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

impl Conv {
    /// Seeded random weights, N(0, 1/fan_in), and small biases, N(0, 0.1): every layer's signal stays
    /// alive, so a broken backend cannot match by outputting ~0.
    pub(crate) fn random(rng: &mut npt_mesh::random::SplitMix64, inp: usize, out: usize) -> Self {
        let scale = 1.0 / (inp as f64).sqrt();
        let weight = (0..inp * out)
            .map(|_| (rng.normal() * scale) as f32)
            .collect();
        let bias = (0..out).map(|_| (rng.normal() * 0.1) as f32).collect();
        Self {
            inp,
            out,
            weight,
            bias,
        }
    }

    /// Checks the parameter counts against `inp -> out`; the error names the convolution.
    pub fn check(&self, name: &str, inp: usize, out: usize) -> Result<(), String> {
        let c = self;
        if c.inp != inp || c.out != out || c.weight.len() != inp * out || c.bias.len() != out {
            return Err(format!(
                "{name}: expected {out}x{inp} with {out} biases, found {}x{} with {} weights and {} biases",
                c.out,
                c.inp,
                c.weight.len(),
                c.bias.len()
            ));
        }
        Ok(())
    }
}

/// SPAdaIN's two 3->C convolutions giving per-vertex gamma and beta from identity xyz.
#[derive(Debug, Clone, PartialEq)]
pub struct Spadain {
    pub gamma: Conv,
    pub beta: Conv,
}

/// `out = conv2(relu(spadain2(conv1(relu(spadain1(x)))))) + conv_res(relu(spadain_res(x)))`.
#[derive(Debug, Clone, PartialEq)]
pub struct ResBlock {
    pub spadain1: Spadain,
    pub spadain2: Spadain,
    pub spadain_res: Spadain,
    pub conv1: Conv,
    pub conv2: Conv,
    pub conv_res: Conv,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    pub config: ModelConfig,
    pub encoder: [Conv; 3],
    /// `decoder.conv1..4`.
    pub decoder: [Conv; 4],
    /// `decoder.spadain_block1..3`.
    pub blocks: [ResBlock; 3],
}

impl Network {
    /// A network with seeded random weights (N(0, 1/fan_in) weights, small biases): for tests,
    /// benchmarks and the clearly-labelled untrained sample model.
    pub fn random(config: ModelConfig, seed: u64) -> Self {
        let mut rng = npt_mesh::random::SplitMix64::new(seed);
        let result: Result<Self, std::convert::Infallible> =
            Self::build(config, |_, inp, out| Ok(Conv::random(&mut rng, inp, out)));
        match result {
            Ok(n) => n,
            Err(never) => match never {},
        }
    }

    /// The network with each convolution made by `conv(name, in, out)` (PyTorch names without
    /// `.weight`/`.bias`): from a file, or random.
    pub(crate) fn build<E>(
        config: ModelConfig,
        mut conv: impl FnMut(&str, usize, usize) -> Result<Conv, E>,
    ) -> Result<Self, E> {
        let [e1, e2, e3] = config.encoder_widths;
        let [d1, d2, d3] = config.decoder_widths;
        let encoder = [
            conv("encoder.conv1", 3, e1)?,
            conv("encoder.conv2", e1, e2)?,
            conv("encoder.conv3", e2, e3)?,
        ];
        let decoder = [
            conv("decoder.conv1", config.bottleneck(), d1)?,
            conv("decoder.conv2", d1, d2)?,
            conv("decoder.conv3", d2, d3)?,
            conv("decoder.conv4", d3, 3)?,
        ];
        let mut block = |k: usize, c: usize| -> Result<ResBlock, E> {
            let p = format!("decoder.spadain_block{k}");
            let mut spadain = |s: &str| -> Result<Spadain, E> {
                Ok(Spadain {
                    gamma: conv(&format!("{p}.{s}.conv_weight"), 3, c)?,
                    beta: conv(&format!("{p}.{s}.conv_bias"), 3, c)?,
                })
            };
            let (spadain1, spadain2, spadain_res) = (
                spadain("spadain1")?,
                spadain("spadain2")?,
                spadain("spadain_res")?,
            );
            Ok(ResBlock {
                spadain1,
                spadain2,
                spadain_res,
                conv1: conv(&format!("{p}.conv1"), c, c)?,
                conv2: conv(&format!("{p}.conv2"), c, c)?,
                conv_res: conv(&format!("{p}.conv_res"), c, c)?,
            })
        };
        let blocks = [block(1, d1)?, block(2, d2)?, block(3, d3)?];
        Ok(Self {
            config,
            encoder,
            decoder,
            blocks,
        })
    }

    /// Every convolution with its PyTorch module name, in the order of [`ModelConfig::convs`].
    pub fn named_convs(&self) -> Vec<(String, &Conv)> {
        let mut v: Vec<(String, &Conv)> = Vec::new();
        for (k, c) in self.encoder.iter().enumerate() {
            v.push((format!("encoder.conv{}", k + 1), c));
        }
        for (k, c) in self.decoder.iter().enumerate() {
            v.push((format!("decoder.conv{}", k + 1), c));
        }
        for (k, b) in self.blocks.iter().enumerate() {
            let p = format!("decoder.spadain_block{}", k + 1);
            for (s, sp) in [
                ("spadain1", &b.spadain1),
                ("spadain2", &b.spadain2),
                ("spadain_res", &b.spadain_res),
            ] {
                v.push((format!("{p}.{s}.conv_weight"), &sp.gamma));
                v.push((format!("{p}.{s}.conv_bias"), &sp.beta));
            }
            for (s, c) in [
                ("conv1", &b.conv1),
                ("conv2", &b.conv2),
                ("conv_res", &b.conv_res),
            ] {
                v.push((format!("{p}.{s}"), c));
            }
        }
        v
    }
}
