//! Model architecture: the two variants of the reference network and their channel widths.

use serde::{Deserialize, Serialize};

/// Which of the reference implementation's two networks a weights file holds. The parameter names and
/// shapes are identical, so files cannot be told apart by their tensors; the metadata says which.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Variant {
    /// The paper's network: per-vertex encoder features, InstanceNorm inside every SPAdaIN.
    #[serde(rename = "instance-norm")]
    InstanceNorm,
    /// What the reference `train.py` trains: encoder features max-pooled over vertices, and the first
    /// ResBlock's SPAdaIN layers modulate without normalizing.
    #[serde(rename = "maxpool")]
    MaxPool,
}

impl Variant {
    pub fn as_str(self) -> &'static str {
        match self {
            Variant::InstanceNorm => "instance-norm",
            Variant::MaxPool => "maxpool",
        }
    }
}

impl std::str::FromStr for Variant {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "instance-norm" | "instancenorm" | "in" => Ok(Variant::InstanceNorm),
            "maxpool" | "max-pool" => Ok(Variant::MaxPool),
            _ => Err(format!(
                "unknown variant {s:?} (expected instance-norm or maxpool)"
            )),
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Architecture of one network. JSON form (the `config` key of a weights file's metadata):
/// `{"variant":"instance-norm","encoder_widths":[64,128,1024],"decoder_widths":[1027,513,256]}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelConfig {
    pub variant: Variant,
    /// Output channels of `encoder.conv1..3`.
    pub encoder_widths: [usize; 3],
    /// Output channels of `decoder.conv1..3` (also the widths of `spadain_block1..3`).
    pub decoder_widths: [usize; 3],
}

impl ModelConfig {
    /// The paper's size: encoder 3-64-128-1024, decoder 1027-513-256-3 (6,054,941 parameters).
    pub fn paper(variant: Variant) -> Self {
        Self {
            variant,
            encoder_widths: [64, 128, 1024],
            decoder_widths: [1027, 513, 256],
        }
    }

    /// A slim network that trains in hours on a CPU: encoder 3-64-128-256, decoder 259-129-64-3.
    pub fn slim(variant: Variant) -> Self {
        Self {
            variant,
            encoder_widths: [64, 128, 256],
            decoder_widths: [259, 129, 64],
        }
    }

    /// Channels entering the decoder: encoder features plus the identity's xyz.
    pub fn bottleneck(&self) -> usize {
        self.encoder_widths[2] + 3
    }

    /// The widest activation, which sizes buffers and vertex chunks.
    pub fn max_width(&self) -> usize {
        self.encoder_widths
            .iter()
            .chain(&self.decoder_widths)
            .copied()
            .max()
            .unwrap_or(0)
            .max(self.bottleneck())
    }

    /// Every 1x1 convolution as (name, in, out), in state_dict order of the reference.
    pub fn convs(&self) -> Vec<(String, usize, usize)> {
        let [e1, e2, e3] = self.encoder_widths;
        let [d1, d2, d3] = self.decoder_widths;
        let mut v = vec![
            ("encoder.conv1".to_string(), 3, e1),
            ("encoder.conv2".into(), e1, e2),
            ("encoder.conv3".into(), e2, e3),
        ];
        let dec_in = [self.bottleneck(), d1, d2, d3];
        let dec_out = [d1, d2, d3, 3];
        for k in 0..4 {
            v.push((format!("decoder.conv{}", k + 1), dec_in[k], dec_out[k]));
        }
        for (k, &c) in self.decoder_widths.iter().enumerate() {
            let p = format!("decoder.spadain_block{}", k + 1);
            for s in ["spadain1", "spadain2", "spadain_res"] {
                v.push((format!("{p}.{s}.conv_weight"), 3, c));
                v.push((format!("{p}.{s}.conv_bias"), 3, c));
            }
            for s in ["conv1", "conv2", "conv_res"] {
                v.push((format!("{p}.{s}"), c, c));
            }
        }
        v
    }

    /// Every tensor name with its PyTorch shape (`[out, in, 1]` weights, `[out]` biases).
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        self.convs()
            .into_iter()
            .flat_map(|(name, i, o)| {
                [
                    (format!("{name}.weight"), vec![o, i, 1]),
                    (format!("{name}.bias"), vec![o]),
                ]
            })
            .collect()
    }

    pub fn parameter_count(&self) -> usize {
        self.convs().iter().map(|(_, i, o)| i * o + o).sum()
    }

    /// Multiply-adds per vertex of one forward pass (all convolutions, SPAdaIN's included).
    pub fn macs_per_vertex(&self) -> usize {
        self.convs().iter().map(|(_, i, o)| i * o).sum()
    }

    pub fn to_json(&self) -> String {
        // Serializing a plain struct of strings and integers cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    pub fn from_json(s: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(s)
    }

    /// Rejects widths the network cannot have.
    pub fn check(&self) -> Result<(), String> {
        if self
            .encoder_widths
            .iter()
            .chain(&self.decoder_widths)
            .any(|&w| w == 0)
        {
            return Err(format!("config has a zero width: {}", self.to_json()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_size_matches_reference() {
        let c = ModelConfig::paper(Variant::InstanceNorm);
        assert_eq!(c.tensor_shapes().len(), 68);
        assert_eq!(c.parameter_count(), 6_054_941);
        assert_eq!(c.bottleneck(), 1027);
    }

    #[test]
    fn json_round_trip() {
        let c = ModelConfig::slim(Variant::MaxPool);
        let j = c.to_json();
        assert_eq!(
            j,
            r#"{"variant":"maxpool","encoder_widths":[64,128,256],"decoder_widths":[259,129,64]}"#
        );
        assert_eq!(ModelConfig::from_json(&j).unwrap(), c);
    }
}
