//! The body model as a file of its own (`assets/weights/npt-body.safetensors`, built into the apps
//! by `npt-runtime`): everything [`BodyModel`] holds, so that fitting needs no kit.
//!
//! Safetensors, little-endian. Tensors (V vertices, T triangles, J bones, K components, N nonzero
//! skin weights, n training identities; matrices row-major):
//!
//! | tensor | dtype | shape |
//! |---|---|---|
//! | `mean` | F32 | [V, 3] |
//! | `components` | F32 (or F16) | [K, V, 3] (scaled by their standard deviation) |
//! | `shape_sd` | F64 | [K] |
//! | `head_regressor` | F64 | [K + 1, J, 3] (intercept, then one slope per coefficient) |
//! | `rotation_regressor` | F64 | [K + 1, J, 3, 3] |
//! | `bone_parents` | I32 | [J] (-1 for the root, else an earlier bone) |
//! | `ref_orientations` | F64 | [J, 3, 3] |
//! | `skin_offsets` | I32 | [V + 1] (compressed rows) |
//! | `skin_bones` | I16 | [N] |
//! | `skin_weights` | F32 | [N] |
//! | `faces` | I32 | [T, 3] |
//! | `identities` | I32 | [n] (the kit identities it learnt from) |
//! | `pose_prior_mean`, `pose_prior_precision` | F64 | [J, 3] |
//!
//! Metadata: `format` ([`FORMAT`]), `format_version` ([`FORMAT_VERSION`]), `components`,
//! `vertices`, `bones`, `bone_labels` (JSON list), `identity_sets` (JSON: kit identity set ->
//! the identities of it the model learnt from), `pose_prior_sets` (JSON list), `kit` (JSON: the
//! kit's own provenance) and `command` (what wrote the file). The values the model computes in
//! f64 are stored in f64 and those it holds in f32 in f32, so a file read back is the model that
//! was written, bit for bit.

use std::collections::{BTreeMap, HashMap};

use glam::{DMat3, DVec3, Vec3};
use npt_core::tensors::{Dim, Safetensors, TensorError};
use safetensors::Dtype;

use super::{BodyModel, PosePrior, POSE_PRIOR_SETS, TRAINING_SETS};
use crate::kit::{Kit, IDENTITY_SETS};
use crate::skinning::{Influences, Rig};

/// `format` in a body-model file's metadata.
pub const FORMAT: &str = "npt-body-model";
/// The layout this reader knows.
pub const FORMAT_VERSION: &str = "1";

#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// Truncated, not safetensors, a tensor missing or of the wrong dtype or shape.
    #[error("body model file: {0}")]
    File(#[from] TensorError),
    #[error("body model metadata: {0}")]
    Metadata(String),
    #[error("body model tensor `{0}` contains NaN or infinite values")]
    NonFinite(String),
    /// Well-formed tensors whose contents are inconsistent (an index out of range, a negative
    /// weight, parents after their children).
    #[error("body model tensor `{name}`: {message}")]
    Invalid { name: String, message: String },
}

fn invalid(name: &str, message: impl Into<String>) -> ModelFileError {
    ModelFileError::Invalid {
        name: name.into(),
        message: message.into(),
    }
}

/// Where a model came from, for the file's metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// What wrote the file (`cargo xtask body-model`).
    pub command: String,
    /// Kit identity set -> the identities of it the model learnt from.
    pub identity_sets: BTreeMap<String, Vec<usize>>,
    /// The kit pose sets the pose prior learnt from.
    pub pose_prior_sets: Vec<String>,
    /// The kit's own provenance (its metadata's `command`, `anny_version`, `seeds`, ...), JSON.
    pub kit: String,
    /// Store the shape components as f16 (half the file; the rest stays exact).
    pub components_f16: bool,
}

impl Provenance {
    /// The provenance of `model` built from `kit`: which of the kit's identity sets its
    /// identities are in (a `test` identity would be listed under `test`, which the checks refuse).
    pub fn of(model: &BodyModel, kit: &Kit, command: &str) -> Self {
        let identity_sets = IDENTITY_SETS
            .iter()
            .filter_map(|&set| {
                let members = kit.identity_set(set)?;
                let ids: Vec<usize> = model
                    .identities()
                    .iter()
                    .copied()
                    .filter(|i| members.contains(i))
                    .collect();
                (!ids.is_empty()).then(|| (set.to_string(), ids))
            })
            .collect();
        let kit_meta: BTreeMap<&str, &str> = [
            "format",
            "format_version",
            "command",
            "anny_version",
            "seeds",
        ]
        .into_iter()
        .filter_map(|k| Some((k, kit.metadata(k)?)))
        .collect();
        Self {
            command: command.to_string(),
            identity_sets,
            pose_prior_sets: POSE_PRIOR_SETS
                .iter()
                .map(|s| s.as_str().to_string())
                .collect(),
            kit: serde_json::to_string(&kit_meta).unwrap_or_default(),
            components_f16: false,
        }
    }
}

/// A file's metadata, read without building the model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFileInfo {
    pub format_version: String,
    pub components: usize,
    pub vertices: usize,
    pub bones: usize,
    /// The dtype the components are stored in ("F32" or "F16").
    pub components_dtype: String,
    pub provenance: Provenance,
    /// The file's size in bytes.
    pub bytes: usize,
}

impl ModelFileInfo {
    /// Reads and checks the metadata (format, version, the sets it names); the tensors are not
    /// read.
    pub fn read(bytes: &[u8]) -> Result<Self, ModelFileError> {
        let t = Safetensors::parse(bytes)?;
        let meta = &t.metadata;
        let get = |k: &str| {
            meta.get(k)
                .map(String::as_str)
                .ok_or_else(|| ModelFileError::Metadata(format!("`{k}` is missing")))
        };
        if get("format")? != FORMAT {
            return Err(ModelFileError::Metadata(format!(
                "format is {:?}, expected {FORMAT:?}",
                get("format")?
            )));
        }
        let version = get("format_version")?;
        if version != FORMAT_VERSION {
            return Err(ModelFileError::Metadata(format!(
                "format_version is {version:?}, this reader knows {FORMAT_VERSION:?}"
            )));
        }
        let number = |k: &str| {
            get(k)?
                .parse::<usize>()
                .map_err(|e| ModelFileError::Metadata(format!("`{k}`: {e}")))
        };
        let json = |k: &str| -> Result<serde_json::Value, ModelFileError> {
            serde_json::from_str(get(k)?)
                .map_err(|e| ModelFileError::Metadata(format!("`{k}` is not JSON: {e}")))
        };
        let identity_sets: BTreeMap<String, Vec<usize>> =
            serde_json::from_value(json("identity_sets")?)
                .map_err(|e| ModelFileError::Metadata(format!("`identity_sets`: {e}")))?;
        let pose_prior_sets: Vec<String> = serde_json::from_value(json("pose_prior_sets")?)
            .map_err(|e| ModelFileError::Metadata(format!("`pose_prior_sets`: {e}")))?;
        let components_dtype = t
            .dtype("components")
            .ok_or_else(|| TensorError::Missing("components".into()))?;
        Ok(Self {
            format_version: version.to_string(),
            components: number("components")?,
            vertices: number("vertices")?,
            bones: number("bones")?,
            components_dtype: components_dtype.clone(),
            provenance: Provenance {
                command: get("command")?.to_string(),
                identity_sets,
                pose_prior_sets,
                kit: get("kit")?.to_string(),
                components_f16: components_dtype == "F16",
            },
            bytes: bytes.len(),
        })
    }

    /// Whether only training data fed the model: every identity set it names is one of
    /// [`TRAINING_SETS`] and the pose prior's sets are [`POSE_PRIOR_SETS`]. An error names what
    /// is not.
    pub fn check_training_sets(&self) -> Result<(), String> {
        if let Some(set) = self
            .provenance
            .identity_sets
            .keys()
            .find(|s| !TRAINING_SETS.contains(&s.as_str()))
        {
            return Err(format!(
                "identities of the kit's `{set}` set fed the shape space and regressors"
            ));
        }
        let want: Vec<&str> = POSE_PRIOR_SETS.iter().map(|s| s.as_str()).collect();
        if self.provenance.pose_prior_sets != want {
            return Err(format!(
                "the pose prior learnt from {:?}, not {want:?}",
                self.provenance.pose_prior_sets
            ));
        }
        Ok(())
    }
}

/// One tensor to write: name, dtype, shape and its little-endian bytes.
struct Raw {
    name: &'static str,
    dtype: Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
}

fn f32_bytes(v: impl IntoIterator<Item = f32>) -> Vec<u8> {
    v.into_iter().flat_map(f32::to_le_bytes).collect()
}

fn f64_bytes(v: impl IntoIterator<Item = f64>) -> Vec<u8> {
    v.into_iter().flat_map(f64::to_le_bytes).collect()
}

fn i32_bytes(v: impl IntoIterator<Item = i32>) -> Vec<u8> {
    v.into_iter().flat_map(i32::to_le_bytes).collect()
}

/// A matrix's entries, row-major.
fn rows(m: &DMat3) -> [f64; 9] {
    m.transpose().to_cols_array()
}

fn max_abs(a: [f64; 9], b: [f64; 9]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

/// Row-major entries -> matrix.
fn from_rows(e: &[f64]) -> DMat3 {
    DMat3::from_cols_slice(e).transpose()
}

impl BodyModel {
    /// The model as a body-model file (see the module comment), with `provenance` in its
    /// metadata. The header is written in a fixed order, so one model always gives the same bytes.
    pub fn to_safetensors(&self, provenance: &Provenance) -> Result<Vec<u8>, ModelFileError> {
        let (v, j, k) = (self.vertex_count(), self.bone_count(), self.shape_count());
        let points = |p: &[Vec3]| p.iter().flat_map(|p| p.to_array()).collect::<Vec<f32>>();
        let components: Vec<f32> = self.components.iter().flat_map(|c| points(c)).collect();
        let (components_dtype, components) = if provenance.components_f16 {
            let half: Vec<u8> = components
                .iter()
                .flat_map(|&x| half::f16::from_f32(x).to_le_bytes())
                .collect();
            (Dtype::F16, half)
        } else {
            (Dtype::F32, f32_bytes(components))
        };
        let inf = &self.influences;
        let raw = vec![
            Raw {
                name: "mean",
                dtype: Dtype::F32,
                shape: vec![v, 3],
                data: f32_bytes(points(&self.mean)),
            },
            Raw {
                name: "components",
                dtype: components_dtype,
                shape: vec![k, v, 3],
                data: components,
            },
            Raw {
                name: "shape_sd",
                dtype: Dtype::F64,
                shape: vec![k],
                data: f64_bytes(self.sd.iter().copied()),
            },
            Raw {
                name: "head_regressor",
                dtype: Dtype::F64,
                shape: vec![k + 1, j, 3],
                data: f64_bytes(
                    self.head_regressor
                        .iter()
                        .flatten()
                        .flat_map(|h| h.to_array()),
                ),
            },
            Raw {
                name: "rotation_regressor",
                dtype: Dtype::F64,
                shape: vec![k + 1, j, 3, 3],
                data: f64_bytes(self.rotation_regressor.iter().flatten().flat_map(rows)),
            },
            Raw {
                name: "bone_parents",
                dtype: Dtype::I32,
                shape: vec![j],
                data: i32_bytes(self.rig.parents.iter().map(|p| p.map_or(-1, |p| p as i32))),
            },
            Raw {
                name: "ref_orientations",
                dtype: Dtype::F64,
                shape: vec![j, 3, 3],
                data: f64_bytes(self.rig.ref_orientations.iter().flat_map(rows)),
            },
            Raw {
                name: "skin_offsets",
                dtype: Dtype::I32,
                shape: vec![v + 1],
                data: i32_bytes(inf.offsets.iter().map(|&o| o as i32)),
            },
            Raw {
                name: "skin_bones",
                dtype: Dtype::I16,
                shape: vec![inf.bones.len()],
                data: inf
                    .bones
                    .iter()
                    .flat_map(|&b| (b as i16).to_le_bytes())
                    .collect(),
            },
            Raw {
                name: "skin_weights",
                dtype: Dtype::F32,
                shape: vec![inf.weights.len()],
                data: f32_bytes(inf.weights.iter().copied()),
            },
            Raw {
                name: "faces",
                dtype: Dtype::I32,
                shape: vec![self.triangles.len(), 3],
                data: i32_bytes(self.triangles.iter().flatten().map(|&i| i as i32)),
            },
            Raw {
                name: "identities",
                dtype: Dtype::I32,
                shape: vec![self.identities.len()],
                data: i32_bytes(self.identities.iter().map(|&i| i as i32)),
            },
            Raw {
                name: "pose_prior_mean",
                dtype: Dtype::F64,
                shape: vec![j, 3],
                data: f64_bytes(self.pose_prior.mean.iter().flat_map(|m| m.to_array())),
            },
            Raw {
                name: "pose_prior_precision",
                dtype: Dtype::F64,
                shape: vec![j, 3],
                data: f64_bytes(self.pose_prior.precision.iter().flat_map(|m| m.to_array())),
            },
        ];
        let views = raw
            .iter()
            .map(|r| {
                safetensors::tensor::TensorView::new(r.dtype, r.shape.clone(), &r.data)
                    .map(|t| (r.name, t))
                    .map_err(|e| TensorError::Format(e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let bytes = safetensors::serialize(views, Some(self.file_metadata(provenance)))
            .map_err(|e| TensorError::Format(e.to_string()))?;
        canonical_header(&bytes)
    }

    fn file_metadata(&self, p: &Provenance) -> HashMap<String, String> {
        [
            ("format", FORMAT.to_string()),
            ("format_version", FORMAT_VERSION.to_string()),
            ("components", self.shape_count().to_string()),
            ("vertices", self.vertex_count().to_string()),
            ("bones", self.bone_count().to_string()),
            (
                "bone_labels",
                serde_json::json!(self.bone_labels).to_string(),
            ),
            (
                "identity_sets",
                serde_json::json!(p.identity_sets).to_string(),
            ),
            (
                "pose_prior_sets",
                serde_json::json!(p.pose_prior_sets).to_string(),
            ),
            ("kit", p.kit.clone()),
            ("command", p.command.clone()),
            (
                "description",
                "npt body model: mean rest shape, shape components, skeleton regressors, \
                 skinning and pose prior learnt from the Anny body kit's training identities \
                 and poses (docs/FIT.md)"
                    .to_string(),
            ),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

/// The same file with its header in a fixed order: the metadata's keys sorted, then the tensors
/// in file order (safetensors writes its metadata map in hash order, so one model would give
/// other bytes on every run).
fn canonical_header(bytes: &[u8]) -> Result<Vec<u8>, ModelFileError> {
    let format = |m: String| ModelFileError::File(TensorError::Format(m));
    let n = bytes
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .map(u64::from_le_bytes)
        .ok_or_else(|| format("no header".into()))? as usize;
    let header = bytes
        .get(8..8 + n)
        .ok_or_else(|| format("header cut short".into()))?;
    let header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(header).map_err(|e| format(e.to_string()))?;
    let mut tensors: Vec<(&String, &serde_json::Value)> = header
        .iter()
        .filter(|(k, _)| k.as_str() != "__metadata__")
        .collect();
    tensors.sort_by_key(|(_, v)| v["data_offsets"][0].as_u64());
    let meta: BTreeMap<String, String> = header
        .get("__metadata__")
        .map(|m| serde_json::from_value(m.clone()))
        .transpose()
        .map_err(|e| format(e.to_string()))?
        .unwrap_or_default();
    let mut out = format!(
        "{{\"__metadata__\":{}",
        serde_json::to_string(&meta).map_err(|e| format(e.to_string()))?
    );
    for (name, info) in tensors {
        let info = serde_json::json!({
            "dtype": info["dtype"], "shape": info["shape"], "data_offsets": info["data_offsets"],
        });
        out.push_str(&format!(
            ",{}:{}",
            serde_json::Value::from(name.as_str()),
            info
        ));
    }
    out.push('}');
    while !out.len().is_multiple_of(8) {
        out.push(' ');
    }
    let mut file = (out.len() as u64).to_le_bytes().to_vec();
    file.extend_from_slice(out.as_bytes());
    file.extend_from_slice(&bytes[8 + n..]);
    Ok(file)
}

fn finite<T: Copy + Into<f64>>(name: &str, values: &[T]) -> Result<(), ModelFileError> {
    if values.iter().all(|&x| x.into().is_finite()) {
        Ok(())
    } else {
        Err(ModelFileError::NonFinite(name.into()))
    }
}

/// A float tensor of `shape`, every value finite.
fn floats32(t: &Safetensors, name: &str, shape: &[Dim]) -> Result<Vec<f32>, ModelFileError> {
    let (_, v) = t.f32_or_f16(name, shape)?;
    finite(name, &v)?;
    Ok(v)
}

fn floats64(t: &Safetensors, name: &str, shape: &[Dim]) -> Result<Vec<f64>, ModelFileError> {
    let (_, v) = t.f64(name, shape)?;
    finite(name, &v)?;
    Ok(v)
}

fn vec3s(v: &[f32]) -> Vec<Vec3> {
    v.chunks_exact(3).map(Vec3::from_slice).collect()
}

fn dvec3s(v: &[f64]) -> Vec<DVec3> {
    v.chunks_exact(3).map(DVec3::from_slice).collect()
}

/// A stored index below `bound`.
fn index(value: i64, bound: usize, name: &str) -> Result<usize, ModelFileError> {
    usize::try_from(value)
        .ok()
        .filter(|&i| i < bound)
        .ok_or_else(|| invalid(name, format!("index {value} is out of range (< {bound})")))
}

impl BodyModel {
    /// Reads a body-model file, checking every tensor's dtype, shape and finiteness and the
    /// consistency of its indices (a truncated file, a wrong shape or a NaN is an error naming
    /// the tensor, never a model that fits wrongly).
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self, ModelFileError> {
        let info = ModelFileInfo::read(bytes)?;
        let t = Safetensors::parse(bytes)?;
        // The sizes come from the metadata; every tensor is checked against them.
        let (v, j, k) = (info.vertices, info.bones, info.components);
        let mean = vec3s(&floats32(&t, "mean", &[Some(v), Some(3)])?);
        let (_, parents) = t.i32("bone_parents", &[Some(j)])?;
        let parents = parents
            .iter()
            .enumerate()
            .map(|(c, &p)| match (c, p) {
                (0, -1) => Ok(None),
                (0, _) => Err(invalid("bone_parents", "bone 0 must be the root (-1)")),
                (_, p) => index(p.into(), c, "bone_parents").map(Some),
            })
            .collect::<Result<Vec<_>, _>>()?;
        let components = floats32(&t, "components", &[Some(k), Some(v), Some(3)])?
            .chunks_exact(3 * v.max(1))
            .map(vec3s)
            .collect();
        let sd = floats64(&t, "shape_sd", &[Some(k)])?;
        if let Some(s) = sd.iter().find(|s| **s <= 0.0) {
            return Err(invalid("shape_sd", format!("a standard deviation of {s}")));
        }
        let per_bone = |values: Vec<f64>, width: usize| -> Vec<Vec<f64>> {
            values
                .chunks_exact(j * width)
                .map(<[f64]>::to_vec)
                .collect()
        };
        let head_regressor = per_bone(
            floats64(&t, "head_regressor", &[Some(k + 1), Some(j), Some(3)])?,
            3,
        )
        .iter()
        .map(|r| dvec3s(r))
        .collect();
        let rotation_regressor = per_bone(
            floats64(
                &t,
                "rotation_regressor",
                &[Some(k + 1), Some(j), Some(3), Some(3)],
            )?,
            9,
        )
        .iter()
        .map(|r| r.chunks_exact(9).map(from_rows).collect())
        .collect();
        let ref_orientations = floats64(&t, "ref_orientations", &[Some(j), Some(3), Some(3)])?
            .chunks_exact(9)
            .map(from_rows)
            .collect();
        let influences = read_influences(&t, v, j)?;
        let (_, faces) = t.i32("faces", &[None, Some(3)])?;
        let triangles = faces
            .chunks_exact(3)
            .map(|f| {
                let mut tri = [0u32; 3];
                for (o, &i) in tri.iter_mut().zip(f) {
                    *o = index(i.into(), v, "faces")? as u32;
                }
                Ok(tri)
            })
            .collect::<Result<Vec<_>, ModelFileError>>()?;
        let (_, ids) = t.i32("identities", &[None])?;
        let identities = ids
            .iter()
            .map(|&i| index(i.into(), usize::MAX, "identities"))
            .collect::<Result<Vec<_>, _>>()?;
        let pose_prior = PosePrior {
            mean: dvec3s(&floats64(&t, "pose_prior_mean", &[Some(j), Some(3)])?),
            precision: dvec3s(&floats64(&t, "pose_prior_precision", &[Some(j), Some(3)])?),
        };
        let bone_labels: Vec<String> = t
            .metadata
            .get("bone_labels")
            .and_then(|s| serde_json::from_str(s).ok())
            .filter(|l: &Vec<String>| l.len() == j)
            .ok_or_else(|| {
                ModelFileError::Metadata(format!("`bone_labels` is not a list of {j} names"))
            })?;
        Ok(Self {
            mean,
            components,
            sd,
            head_regressor,
            rotation_regressor,
            rig: Rig {
                parents,
                ref_orientations,
            },
            influences,
            triangles,
            identities,
            pose_prior,
            bone_labels,
        })
    }
}

fn read_influences(t: &Safetensors, v: usize, j: usize) -> Result<Influences, ModelFileError> {
    let (_, offsets) = t.i32("skin_offsets", &[Some(v + 1)])?;
    let (s, bones) = t.i16("skin_bones", &[None])?;
    let (_, weights) = t.f32("skin_weights", &[Some(s[0])])?;
    finite("skin_weights", &weights)?;
    let offsets = offsets
        .iter()
        .map(|&o| index(o.into(), bones.len() + 1, "skin_offsets").map(|o| o as u32))
        .collect::<Result<Vec<u32>, _>>()?;
    if offsets.first() != Some(&0)
        || offsets.last() != Some(&(bones.len() as u32))
        || offsets.windows(2).any(|w| w[1] < w[0])
    {
        return Err(invalid(
            "skin_offsets",
            format!(
                "rows must run from 0 up to the {} weights, never back",
                bones.len()
            ),
        ));
    }
    let bones = bones
        .iter()
        .map(|&b| index(b.into(), j, "skin_bones").map(|b| b as u16))
        .collect::<Result<Vec<u16>, _>>()?;
    if let Some(w) = weights.iter().find(|w| **w < 0.0) {
        return Err(invalid("skin_weights", format!("a negative weight ({w})")));
    }
    Ok(Influences {
        offsets,
        bones,
        weights,
    })
}

impl BodyModel {
    /// How far `other` is from this model. `Err` names a difference of structure (sizes,
    /// triangles, skinning, bone tree, labels, training identities); `Ok` is the largest
    /// numeric difference: of the mean shape and the components (metres; a component is
    /// compared up to its sign, which an eigen-decomposition may flip, its regressor slopes with
    /// the same sign), of the standard deviations (relative), of the regressors, reference
    /// orientations and the pose prior (relative to 1 + the value). Two builds from one kit on
    /// one machine give 0.
    pub fn max_difference(&self, other: &BodyModel) -> Result<f64, String> {
        let same = |what: &str, equal: bool| {
            if equal {
                Ok(())
            } else {
                Err(format!("the {what} differ"))
            }
        };
        same(
            "sizes",
            (self.vertex_count(), self.bone_count(), self.shape_count())
                == (
                    other.vertex_count(),
                    other.bone_count(),
                    other.shape_count(),
                ),
        )?;
        same("triangles", self.triangles == other.triangles)?;
        same("bone trees", self.rig.parents == other.rig.parents)?;
        same("bone labels", self.bone_labels == other.bone_labels)?;
        same("training identities", self.identities == other.identities)?;
        let (a, b) = (&self.influences, &other.influences);
        same(
            "skinning weights",
            a.offsets == b.offsets && a.bones == b.bones && a.weights == b.weights,
        )?;
        let rel = |x: f64, y: f64| (x - y).abs() / (1.0 + x.abs().max(y.abs()));
        let points = |p: &[Vec3], q: &[Vec3], sign: f32| {
            p.iter()
                .zip(q)
                .map(|(x, y)| f64::from((*x - *y * sign).abs().max_element()))
                .fold(0.0, f64::max)
        };
        let mut worst = points(&self.mean, &other.mean, 1.0);
        let mut signs = vec![1.0f64];
        for ((c, d), (s, t)) in self
            .components
            .iter()
            .zip(&other.components)
            .zip(self.sd.iter().zip(&other.sd))
        {
            let dot: f64 = c.iter().zip(d).map(|(x, y)| f64::from(x.dot(*y))).sum();
            let sign = if dot < 0.0 { -1.0 } else { 1.0 };
            signs.push(sign);
            worst = worst.max(points(c, d, sign as f32)).max(rel(*s, *t));
        }
        for (k, sign) in signs.iter().enumerate() {
            for (x, y) in self.head_regressor[k].iter().zip(&other.head_regressor[k]) {
                worst = worst.max((*x - *y * *sign).abs().max_element());
            }
            for (x, y) in self.rotation_regressor[k]
                .iter()
                .zip(&other.rotation_regressor[k])
            {
                worst = worst.max(max_abs(rows(x), rows(&(*y * *sign))));
            }
        }
        for (x, y) in self
            .rig
            .ref_orientations
            .iter()
            .zip(&other.rig.ref_orientations)
        {
            worst = worst.max(max_abs(rows(x), rows(y)));
        }
        let (p, q) = (&self.pose_prior, &other.pose_prior);
        for (x, y) in p
            .mean
            .iter()
            .zip(&q.mean)
            .chain(p.precision.iter().zip(&q.precision))
        {
            for (s, t) in x.to_array().iter().zip(y.to_array()) {
                worst = worst.max(rel(*s, t));
            }
        }
        Ok(worst)
    }
}
