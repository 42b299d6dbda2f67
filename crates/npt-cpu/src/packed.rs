//! The network rearranged for the CPU pipeline: GEMM operands as views into the PyTorch-layout
//! weights, and every 3-input convolution (SPAdaIN's, encoder conv1, the xyz columns of decoder
//! conv1) split per coordinate (see [`Lin3`]). Built once per engine.
//!
//! Most biases are dropped: InstanceNorm subtracts each channel's mean, so a per-channel constant
//! added before it cancels exactly. That holds for every convolution whose output is normalized
//! next (all of them in the instance-norm variant, except the last); the ResBlock branches' biases
//! pass through the next decoder convolution as a constant and cancel in the block after it. What
//! survives: the max-pool variant's un-normalized first block (decoder conv1 and block conv1
//! biases), and the output layer, whose bias absorbs the last block's residual biases.

use crate::kernels::Lin3;
use crate::CpuError;
use npt_core::config::Variant;
use npt_core::network::{Conv, Network, Spadain};

/// An `inp -> out` convolution without bias for `Y[out, rows] = W * X[inp, rows]`: row `o` of
/// `W` is `weight[o * stride..][..inp]`, so a view can take the leading columns of a wider weight.
#[derive(Debug, Clone)]
pub struct Dense {
    pub inp: usize,
    pub out: usize,
    pub stride: usize,
    pub weight: Vec<f32>,
}

impl Dense {
    pub(crate) fn new(c: &Conv) -> Self {
        Self {
            inp: c.inp,
            out: c.out,
            stride: c.inp,
            weight: c.weight.clone(),
        }
    }
}

#[derive(Debug, Clone)]
pub struct Modulation {
    pub gamma: Lin3,
    pub beta: Lin3,
}

impl Modulation {
    fn new(s: &Spadain) -> Self {
        Self {
            gamma: Lin3::from_rows(&s.gamma.weight, 3, &s.gamma.bias),
            beta: Lin3::from_rows(&s.beta.weight, 3, &s.beta.bias),
        }
    }
}

#[derive(Debug, Clone)]
pub struct Block {
    pub width: usize,
    pub spadain1: Modulation,
    pub spadain2: Modulation,
    pub spadain_res: Modulation,
    pub conv1: Dense,
    pub conv2: Dense,
    pub conv_res: Dense,
    /// Needed only where SPAdaIN2 does not normalize (max-pool variant, first block).
    pub conv1_bias: Vec<f32>,
}

#[derive(Debug, Clone)]
pub struct Packed {
    pub variant: Variant,
    /// `encoder.conv1` (3 -> e1). Its output is never stored, only evaluated in the next
    /// convolution's prologue, with statistics from the pose's covariance; its bias cancels under
    /// InstanceNorm, so only the weights are used.
    pub enc1: Lin3,
    pub enc2: Dense,
    pub enc3: Dense,
    /// `decoder.conv1` restricted to the encoder-feature inputs (a view into the full weight).
    pub dec1_features: Dense,
    /// `decoder.conv1`'s identity-xyz columns with its bias: applied when seeding the output, so
    /// the GEMM only sees the encoder features.
    pub dec1_xyz: Lin3,
    /// `decoder.conv2..4`.
    pub dec: [Dense; 3],
    /// `decoder.conv4.bias + W4 (conv_res.bias + conv2.bias)` of the last block.
    pub out_bias: Vec<f32>,
    pub blocks: [Block; 3],
    pub widths: Widths,
}

#[derive(Debug, Clone, Copy)]
pub struct Widths {
    pub e: [usize; 3],
    pub d: [usize; 3],
    /// Widest stored activation (encoder conv2/conv3 outputs, decoder activations).
    pub stored: usize,
}

fn check_conv(name: &str, c: &Conv, inp: usize, out: usize) -> Result<(), CpuError> {
    c.check(name, inp, out).map_err(CpuError::Shape)
}

impl Packed {
    pub fn new(net: &Network) -> Result<Self, CpuError> {
        let cfg = net.config;
        cfg.check().map_err(CpuError::Config)?;
        // Every shape is checked here, so the raw-pointer GEMM calls later rely only on widths.
        let names = net.named_convs();
        let expected = cfg.convs();
        if names.len() != expected.len() {
            return Err(CpuError::Shape("unexpected number of convolutions".into()));
        }
        for ((name, conv), (_, inp, out)) in names.into_iter().zip(expected) {
            check_conv(&name, conv, inp, out)?;
        }
        let [e1, e2, e3] = cfg.encoder_widths;
        let d = cfg.decoder_widths;
        let w1 = &net.decoder[0];
        let bottleneck = cfg.bottleneck();
        let blocks = std::array::from_fn(|k| {
            let b = &net.blocks[k];
            Block {
                width: d[k],
                spadain1: Modulation::new(&b.spadain1),
                spadain2: Modulation::new(&b.spadain2),
                spadain_res: Modulation::new(&b.spadain_res),
                conv1: Dense::new(&b.conv1),
                conv2: Dense::new(&b.conv2),
                conv_res: Dense::new(&b.conv_res),
                conv1_bias: b.conv1.bias.clone(),
            }
        });
        let last = &net.blocks[2];
        let w4 = &net.decoder[3];
        let out_bias = w4
            .weight
            .chunks_exact(w4.inp)
            .zip(&w4.bias)
            .map(|(row, &b)| {
                let res = row
                    .iter()
                    .zip(last.conv_res.bias.iter().zip(&last.conv2.bias))
                    .map(|(&w, (&r, &c))| f64::from(w) * (f64::from(r) + f64::from(c)))
                    .sum::<f64>();
                (f64::from(b) + res) as f32
            })
            .collect();
        Ok(Self {
            variant: cfg.variant,
            enc1: Lin3::from_rows(&net.encoder[0].weight, 3, &vec![0.0; e1]),
            enc2: Dense::new(&net.encoder[1]),
            enc3: Dense::new(&net.encoder[2]),
            dec1_features: Dense {
                inp: e3,
                out: w1.out,
                stride: bottleneck,
                weight: w1.weight.clone(),
            },
            dec1_xyz: Lin3::from_rows(&w1.weight[e3..], bottleneck, &w1.bias),
            dec: [
                Dense::new(&net.decoder[1]),
                Dense::new(&net.decoder[2]),
                Dense::new(&net.decoder[3]),
            ],
            out_bias,
            blocks,
            widths: Widths {
                e: [e1, e2, e3],
                d,
                stored: e2.max(e3).max(d[0]).max(d[1]).max(d[2]),
            },
        })
    }
}
