//! The correspondence network's architecture: `corr-v1` or `corr-v2` and seven channel widths
//! (`training/npt_train/corr_model.py`, `CorrConfig`).

use serde::{Deserialize, Serialize};

/// The two architectures of `CorrNet`, named in a config by their `architecture` value.
///
/// - `corr-v1`: `conv4` reads `[f2, g1]` (`w2 + w3` channels), `conv6` reads `[f4, g2]` (`w4 + w5`).
///   The pooled columns add a per-channel constant in front of an InstanceNorm, which cancels it: the
///   network has no pooled context (see [`CorrConfig::live_macs_per_vertex`]).
/// - `corr-v2`: `conv4` reads `f2`, `conv6` reads `f4`, and the pooled codes enter after the norm as a
///   per-channel bias made by one more 1x1 convolution each (`global4: w3 -> w4` on `g1`,
///   `global6: w5 -> w6` on `g2`, once per mesh).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CorrArchitecture {
    V1,
    V2,
}

impl CorrArchitecture {
    /// Every architecture this build reads, oldest first.
    pub const ALL: [CorrArchitecture; 2] = [CorrArchitecture::V1, CorrArchitecture::V2];

    /// The `architecture` value of a config (`corr-v1`, `corr-v2`).
    pub fn name(self) -> &'static str {
        match self {
            CorrArchitecture::V1 => "corr-v1",
            CorrArchitecture::V2 => "corr-v2",
        }
    }

    /// The architecture a config's `architecture` value names, if this build knows it.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }

    /// Every known name, for messages: `corr-v1, corr-v2`.
    pub fn names() -> String {
        Self::ALL.map(Self::name).join(", ")
    }

    /// True where the pooled codes enter after the InstanceNorm (`global4`/`global6` exist).
    pub fn pooled_after_norm(self) -> bool {
        self == CorrArchitecture::V2
    }
}

impl std::fmt::Display for CorrArchitecture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Architecture of one correspondence network. JSON form (the `config` key of a weights file's
/// metadata, written by `npt_train.corr_train.save_corr_weights`):
/// `{"architecture":"corr-v2","widths":[64,128,256,256,512,256,128]}`.
///
/// `widths` are the output channels of `conv1..conv7`; `conv8` maps `w7` to the 3 canonical
/// coordinates. What `conv4`/`conv6` read depends on the [`CorrArchitecture`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CorrConfig {
    pub architecture: CorrArchitecture,
    pub widths: [usize; 7],
}

#[derive(Serialize, Deserialize)]
struct Json {
    architecture: String,
    widths: Vec<usize>,
}

/// The widths `npt_train.corr_model.CorrConfig` defaults to.
pub const DEFAULT_WIDTHS: [usize; 7] = [64, 128, 256, 256, 512, 256, 128];

impl Default for CorrConfig {
    /// What `npt_train.corr_model.CorrConfig()` is: corr-v2 at [`DEFAULT_WIDTHS`].
    fn default() -> Self {
        Self::v2(DEFAULT_WIDTHS)
    }
}

impl CorrConfig {
    pub fn v1(widths: [usize; 7]) -> Self {
        Self {
            architecture: CorrArchitecture::V1,
            widths,
        }
    }

    pub fn v2(widths: [usize; 7]) -> Self {
        Self {
            architecture: CorrArchitecture::V2,
            widths,
        }
    }

    /// Every per-vertex 1x1 convolution as (in, out) channels, `conv1..conv8` in order.
    pub fn in_out(&self) -> [(usize, usize); 8] {
        let [w1, w2, w3, w4, w5, w6, w7] = self.widths;
        let (conv4_in, conv6_in) = match self.architecture {
            CorrArchitecture::V1 => (w2 + w3, w4 + w5),
            CorrArchitecture::V2 => (w2, w4),
        };
        [
            (3, w1),
            (w1, w2),
            (w2, w3),
            (conv4_in, w4),
            (w4, w5),
            (conv6_in, w6),
            (w6, w7),
            (w7, 3),
        ]
    }

    /// The per-mesh convolutions on the pooled codes as (PyTorch module name, in, out): `global4`
    /// (`g1`, `w3 -> w4`) and `global6` (`g2`, `w5 -> w6`) in corr-v2, none in corr-v1.
    pub fn globals(&self) -> Vec<(String, usize, usize)> {
        let [_, _, w3, w4, w5, w6, _] = self.widths;
        if self.architecture.pooled_after_norm() {
            vec![("global4".into(), w3, w4), ("global6".into(), w5, w6)]
        } else {
            Vec::new()
        }
    }

    /// Every convolution as (PyTorch module name, in, out), in state_dict order: `conv1..conv8`,
    /// then the [`globals`](Self::globals).
    pub fn convs(&self) -> Vec<(String, usize, usize)> {
        self.in_out()
            .iter()
            .enumerate()
            .map(|(k, &(i, o))| (format!("conv{}", k + 1), i, o))
            .chain(self.globals())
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
        self.convs().iter().map(|(_, i, o)| i * o + o).sum()
    }

    /// Multiply-adds per vertex of the network as written (`CorrConfig.macs_per_vertex` in Python):
    /// the per-vertex convolutions; corr-v2's global convolutions run once per mesh, not per vertex.
    pub fn macs_per_vertex(&self) -> usize {
        self.in_out().iter().map(|(i, o)| i * o).sum()
    }

    /// Multiply-adds per vertex that can change the output, what the fast engines run. Every
    /// convolution but the last feeds an InstanceNorm, which removes any per-channel constant. In
    /// corr-v1 the pooled vectors `g1`, `g2` are the same at every vertex, so their columns of
    /// `conv4`/`conv6` add such a constant and cancel, and `conv3`/`conv5`, which only feed them,
    /// cancel with them. In corr-v2 everything is live: `conv3`/`conv5` make the pooled codes that
    /// enter after the norm.
    pub fn live_macs_per_vertex(&self) -> usize {
        match self.architecture {
            CorrArchitecture::V1 => {
                let [w1, w2, _, w4, _, w6, w7] = self.widths;
                3 * w1 + w1 * w2 + w2 * w4 + w4 * w6 + w6 * w7 + w7 * 3
            }
            CorrArchitecture::V2 => self.macs_per_vertex(),
        }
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
            architecture: self.architecture.name().into(),
            widths: self.widths.to_vec(),
        };
        // Serializing a string and integers cannot fail.
        serde_json::to_string(&j).unwrap_or_default()
    }

    /// Parses and checks a config; the error says what is wrong with the text.
    pub fn from_json(s: &str) -> Result<Self, String> {
        let j: Json = serde_json::from_str(s).map_err(|e| format!("{e} in {s}"))?;
        let architecture = CorrArchitecture::from_name(&j.architecture).ok_or_else(|| {
            format!(
                "architecture {:?} is not one of {}",
                j.architecture,
                CorrArchitecture::names()
            )
        })?;
        let widths: [usize; 7] = j.widths.as_slice().try_into().map_err(|_| {
            format!(
                "{architecture} has 7 widths, the config lists {}: {s}",
                j.widths.len()
            )
        })?;
        let c = Self {
            architecture,
            widths,
        };
        c.check()?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_matches_python() {
        // python: CorrConfig().to_json(), CorrConfig(architecture="corr-v1").to_json()
        let v2 = CorrConfig::default();
        assert_eq!(v2.architecture, CorrArchitecture::V2);
        assert_eq!(
            v2.to_json(),
            r#"{"architecture":"corr-v2","widths":[64,128,256,256,512,256,128]}"#
        );
        let v1 = CorrConfig::v1(DEFAULT_WIDTHS);
        assert_eq!(
            v1.to_json(),
            r#"{"architecture":"corr-v1","widths":[64,128,256,256,512,256,128]}"#
        );
        for c in [v1, v2, CorrConfig::v2([17, 40, 67, 70, 33, 65, 19])] {
            assert_eq!(CorrConfig::from_json(&c.to_json()).unwrap(), c);
        }
    }

    #[test]
    fn default_size_v1() {
        let c = CorrConfig::v1(DEFAULT_WIDTHS);
        // python: CorrConfig(architecture="corr-v1").macs_per_vertex()
        assert_eq!(c.macs_per_vertex(), 500_288);
        assert_eq!(c.live_macs_per_vertex(), 139_840);
        assert_eq!(c.tensor_shapes().len(), 16);
        assert_eq!(
            c.tensor_shapes()[6],
            ("conv4.weight".into(), vec![256, 384, 1])
        );
        assert!(c.globals().is_empty());
        // python: sum(p.numel() for p in CorrNet(CorrConfig(architecture="corr-v1")).parameters())
        assert_eq!(c.parameter_count(), 501_891);
    }

    #[test]
    fn default_size_v2() {
        let c = CorrConfig::default();
        // python: CorrConfig().macs_per_vertex(); CorrNet(CorrConfig()) parameter count
        assert_eq!(c.macs_per_vertex(), 303_680);
        assert_eq!(c.live_macs_per_vertex(), 303_680);
        assert_eq!(c.parameter_count(), 502_403);
        let shapes = c.tensor_shapes();
        assert_eq!(shapes.len(), 20);
        assert_eq!(shapes[6], ("conv4.weight".into(), vec![256, 128, 1]));
        assert_eq!(shapes[10], ("conv6.weight".into(), vec![256, 256, 1]));
        assert_eq!(shapes[16], ("global4.weight".into(), vec![256, 256, 1]));
        assert_eq!(shapes[17], ("global4.bias".into(), vec![256]));
        assert_eq!(shapes[18], ("global6.weight".into(), vec![256, 512, 1]));
        assert_eq!(shapes[19], ("global6.bias".into(), vec![256]));
    }

    #[test]
    fn awkward_sizes_match_python() {
        // python: CorrConfig([17, 40, 67, 70, 33, 65, 19], a).macs_per_vertex() and parameter counts
        let w = [17, 40, 67, 70, 33, 65, 19];
        assert_eq!(CorrConfig::v1(w).macs_per_vertex(), 21_198);
        assert_eq!(CorrConfig::v1(w).parameter_count(), 21_512);
        assert_eq!(CorrConfig::v2(w).macs_per_vertex(), 14_363);
        assert_eq!(CorrConfig::v2(w).parameter_count(), 21_647);
        assert_eq!(
            CorrConfig::v2(w).in_out(),
            [
                (3, 17),
                (17, 40),
                (40, 67),
                (40, 70),
                (70, 33),
                (70, 65),
                (65, 19),
                (19, 3)
            ]
        );
    }

    #[test]
    fn bad_configs_are_errors() {
        for (text, needle) in [
            (
                r#"{"architecture":"corr-v3","widths":[1,2,3,4,5,6,7]}"#,
                "corr-v3",
            ),
            (r#"{"architecture":"corr-v1","widths":[1,2,3]}"#, "7 widths"),
            (
                r#"{"architecture":"corr-v2","widths":[1,2,3,4,5,6,7,8]}"#,
                "corr-v2 has 7 widths",
            ),
            (
                r#"{"architecture":"corr-v1","widths":[1,2,0,4,5,6,7]}"#,
                "zero width",
            ),
            (
                r#"{"architecture":"corr-v2","widths":[1,2,3,4,5,0,7]}"#,
                "zero width",
            ),
            (r#"{"architecture":"corr-v2"}"#, "widths"),
            (r#"{"widths":[1,2,3,4,5,6,7]}"#, "architecture"),
            ("not json", "not json"),
        ] {
            let e = CorrConfig::from_json(text).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
}
