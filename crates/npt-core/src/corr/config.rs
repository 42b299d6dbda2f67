//! The correspondence network's architecture: seven channel widths (`training/npt_train/corr_model.py`,
//! `CorrConfig`).

use serde::{Deserialize, Serialize};

/// The `architecture` value of a correspondence network's config.
pub const ARCHITECTURE: &str = "corr-v1";

/// Architecture of one correspondence network. JSON form (the `config` key of a weights file's
/// metadata, written by `npt_train.corr_train.save_corr_weights`):
/// `{"architecture":"corr-v1","widths":[64,128,256,256,512,256,128]}`.
///
/// `widths` are the output channels of `conv1..conv7`; `conv8` maps `w7` to the 3 canonical
/// coordinates. `conv4` reads `[f2, g1]` (`w2 + w3` channels), `conv6` reads `[f4, g2]` (`w4 + w5`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CorrConfig {
    pub widths: [usize; 7],
}

#[derive(Serialize, Deserialize)]
struct Json {
    architecture: String,
    widths: Vec<usize>,
}

impl Default for CorrConfig {
    /// The widths `npt_train.corr_model.CorrConfig` defaults to.
    fn default() -> Self {
        Self {
            widths: [64, 128, 256, 256, 512, 256, 128],
        }
    }
}

impl CorrConfig {
    /// Every 1x1 convolution as (in, out) channels, `conv1..conv8` in order.
    pub fn in_out(&self) -> [(usize, usize); 8] {
        let [w1, w2, w3, w4, w5, w6, w7] = self.widths;
        [
            (3, w1),
            (w1, w2),
            (w2, w3),
            (w2 + w3, w4),
            (w4, w5),
            (w4 + w5, w6),
            (w6, w7),
            (w7, 3),
        ]
    }

    /// Every convolution as (PyTorch module name, in, out), in state_dict order.
    pub fn convs(&self) -> Vec<(String, usize, usize)> {
        self.in_out()
            .iter()
            .enumerate()
            .map(|(k, &(i, o))| (format!("conv{}", k + 1), i, o))
            .collect()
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
        self.in_out().iter().map(|(i, o)| i * o + o).sum()
    }

    /// Multiply-adds per vertex of the network as written (`CorrConfig.macs_per_vertex` in Python).
    pub fn macs_per_vertex(&self) -> usize {
        self.in_out().iter().map(|(i, o)| i * o).sum()
    }

    /// Multiply-adds per vertex that can change the output, what the fast engines run. Every
    /// convolution but the last feeds an InstanceNorm, which removes any per-channel constant; the
    /// pooled vectors `g1`, `g2` are the same at every vertex, so their columns of `conv4`/`conv6`
    /// add such a constant and cancel, and `conv3`/`conv5`, which only feed them, cancel with them.
    pub fn live_macs_per_vertex(&self) -> usize {
        let [w1, w2, _, w4, _, w6, w7] = self.widths;
        3 * w1 + w1 * w2 + w2 * w4 + w4 * w6 + w6 * w7 + w7 * 3
    }

    /// The widest activation.
    pub fn max_width(&self) -> usize {
        self.widths.iter().copied().max().unwrap_or(0)
    }

    /// Rejects widths the network cannot have.
    pub fn check(&self) -> Result<(), String> {
        if self.widths.contains(&0) {
            return Err(format!("config has a zero width: {}", self.to_json()));
        }
        Ok(())
    }

    pub fn to_json(&self) -> String {
        // Compact, fixed key order: the same text as Python's `CorrConfig.to_json`.
        let j = Json {
            architecture: ARCHITECTURE.into(),
            widths: self.widths.to_vec(),
        };
        // Serializing a string and integers cannot fail.
        serde_json::to_string(&j).unwrap_or_default()
    }

    /// Parses and checks a config; the error says what is wrong with the text.
    pub fn from_json(s: &str) -> Result<Self, String> {
        let j: Json = serde_json::from_str(s).map_err(|e| format!("{e} in {s}"))?;
        if j.architecture != ARCHITECTURE {
            return Err(format!(
                "architecture {:?} is not {ARCHITECTURE:?}",
                j.architecture
            ));
        }
        let widths: [usize; 7] = j.widths.as_slice().try_into().map_err(|_| {
            format!(
                "{ARCHITECTURE} has 7 widths, the config lists {}: {s}",
                j.widths.len()
            )
        })?;
        let c = Self { widths };
        c.check()?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_matches_python() {
        let c = CorrConfig::default();
        assert_eq!(
            c.to_json(),
            r#"{"architecture":"corr-v1","widths":[64,128,256,256,512,256,128]}"#
        );
        assert_eq!(CorrConfig::from_json(&c.to_json()).unwrap(), c);
    }

    #[test]
    fn default_size() {
        let c = CorrConfig::default();
        // python: CorrConfig().macs_per_vertex()
        assert_eq!(c.macs_per_vertex(), 500_288);
        assert_eq!(c.live_macs_per_vertex(), 139_840);
        assert_eq!(c.tensor_shapes().len(), 16);
        assert_eq!(
            c.tensor_shapes()[6],
            ("conv4.weight".into(), vec![256, 384, 1])
        );
        assert_eq!(
            c.parameter_count(),
            500_288 + 64 + 128 + 256 + 256 + 512 + 256 + 128 + 3
        );
    }

    #[test]
    fn bad_configs_are_errors() {
        for (text, needle) in [
            (
                r#"{"architecture":"corr-v2","widths":[1,2,3,4,5,6,7]}"#,
                "corr-v2",
            ),
            (r#"{"architecture":"corr-v1","widths":[1,2,3]}"#, "7 widths"),
            (
                r#"{"architecture":"corr-v1","widths":[1,2,0,4,5,6,7]}"#,
                "zero width",
            ),
            (r#"{"architecture":"corr-v1"}"#, "widths"),
            ("not json", "not json"),
        ] {
            let e = CorrConfig::from_json(text).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
}
