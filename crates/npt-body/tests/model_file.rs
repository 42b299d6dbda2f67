//! The body-model file: a model written and read back is the same model, one model always gives
//! the same bytes, and a damaged file (truncated, a tensor of the wrong shape, a NaN, an index out
//! of range, another format) is a typed error, never a model.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::OnceLock;

use npt_body::model::TRAINING_SETS;
use npt_body::{BodyModel, Kit, ModelFileError, ModelFileInfo, Provenance};
use npt_core::tensors::TensorError;
use safetensors::{Dtype, SafeTensors};

fn kit() -> &'static Kit {
    static KIT: OnceLock<Kit> = OnceLock::new();
    KIT.get_or_init(|| {
        let path =
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors");
        Kit::load(&path).expect("committed kit loads")
    })
}

/// A small model (6 components) written once.
fn written() -> &'static (BodyModel, Vec<u8>) {
    static FILE: OnceLock<(BodyModel, Vec<u8>)> = OnceLock::new();
    FILE.get_or_init(|| {
        let model = BodyModel::build(kit(), 6).expect("model builds");
        let bytes = model
            .to_safetensors(&Provenance::of(&model, kit(), "tests/model_file.rs"))
            .expect("serializes");
        (model, bytes)
    })
}

/// The file with tensor `name` replaced by `data` of `dtype` and `shape` (everything else kept).
fn with_tensor(
    bytes: &[u8],
    name: &str,
    dtype: Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
) -> Vec<u8> {
    let st = SafeTensors::deserialize(bytes).expect("valid file");
    let (_, meta) = SafeTensors::read_metadata(bytes).expect("header");
    let mut tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
        .collect();
    for t in &mut tensors {
        if t.0 == name {
            *t = (name.to_string(), dtype, shape.clone(), data.clone());
        }
    }
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
        .iter()
        .map(|(n, d, s, b)| {
            let v = safetensors::tensor::TensorView::new(*d, s.clone(), b).expect("view");
            (n.clone(), v)
        })
        .collect();
    let metadata: Option<HashMap<String, String>> = meta.metadata().clone();
    safetensors::serialize(views, metadata).expect("serialize")
}

/// The file with metadata entry `key` set to `value`.
fn with_metadata(bytes: &[u8], key: &str, value: &str) -> Vec<u8> {
    let st = SafeTensors::deserialize(bytes).expect("valid file");
    let (_, meta) = SafeTensors::read_metadata(bytes).expect("header");
    let mut metadata = meta.metadata().clone().unwrap_or_default();
    metadata.insert(key.into(), value.into());
    safetensors::serialize(st.tensors(), Some(metadata)).expect("serialize")
}

fn tensor_bytes(bytes: &[u8], name: &str) -> Vec<u8> {
    let st = SafeTensors::deserialize(bytes).expect("valid file");
    st.tensor(name).expect("tensor").data().to_vec()
}

#[test]
fn a_model_reads_back_bit_for_bit_and_writes_the_same_bytes_again() {
    let (model, bytes) = written();
    let back = BodyModel::from_safetensors(bytes).expect("reads back");
    assert_eq!(model.max_difference(&back), Ok(0.0));
    assert_eq!(back.bone_labels(), kit().bone_labels());
    assert_eq!(back.identities(), model.identities());
    // The same model posed by both: the same vertices, to the bit.
    let beta = [0.7, -1.2, 0.3];
    assert_eq!(model.rest_shape(&beta), back.rest_shape(&beta));
    // The header's order is fixed: writing again gives the same bytes.
    let again = model
        .to_safetensors(&Provenance::of(model, kit(), "tests/model_file.rs"))
        .expect("serializes");
    assert!(again == *bytes, "a second write differs");
    // Read back and written again: still the same bytes.
    let info = ModelFileInfo::read(bytes).expect("metadata");
    let rewritten = back.to_safetensors(&info.provenance).expect("serializes");
    assert!(rewritten == *bytes, "a model read back writes other bytes");
}

#[test]
fn the_metadata_names_the_training_sets_and_the_command() {
    let (model, bytes) = written();
    let info = ModelFileInfo::read(bytes).expect("metadata");
    assert_eq!(info.components, 6);
    assert_eq!(info.vertices, kit().vertex_count());
    assert_eq!(info.bones, kit().bone_count());
    assert_eq!(info.components_dtype, "F32");
    assert_eq!(info.provenance.command, "tests/model_file.rs");
    let sets: Vec<&str> = info
        .provenance
        .identity_sets
        .keys()
        .map(String::as_str)
        .collect();
    assert_eq!(sets, ["train", "train_ext", "val"]);
    let mut ids: Vec<usize> = info
        .provenance
        .identity_sets
        .values()
        .flatten()
        .copied()
        .collect();
    ids.sort_unstable();
    assert_eq!(ids, model.identities());
    assert_eq!(info.provenance.pose_prior_sets, ["train_ext"]);
    assert_eq!(info.check_training_sets(), Ok(()));
    let kit_meta: serde_json::Value = serde_json::from_str(&info.provenance.kit).expect("JSON");
    assert_eq!(kit_meta["format"], "npt-anny-kit");

    // A file whose metadata names a benchmark set fails the check, for identities or poses.
    let mut bad = info.clone();
    bad.provenance.identity_sets.insert("test".into(), vec![3]);
    assert!(bad.check_training_sets().unwrap_err().contains("`test`"));
    let mut bad = info.clone();
    bad.provenance
        .pose_prior_sets
        .push("wide_unseen".to_string());
    assert!(bad.check_training_sets().is_err());
    assert!(TRAINING_SETS.iter().all(|s| *s != "test"));
}

#[test]
fn a_truncated_file_is_a_truncation_error() {
    let (_, bytes) = written();
    for len in [0, 7, 100, bytes.len() / 2, bytes.len() - 1] {
        match BodyModel::from_safetensors(&bytes[..len]) {
            Err(ModelFileError::File(TensorError::Truncated(_))) => {}
            other => panic!("{len} bytes: {:?}", other.err()),
        }
    }
}

#[test]
fn a_tensor_of_the_wrong_shape_or_dtype_is_named() {
    let (model, bytes) = written();
    let v = model.vertex_count();
    // The mean with one vertex too few.
    let mean = tensor_bytes(bytes, "mean");
    let short = with_tensor(
        bytes,
        "mean",
        Dtype::F32,
        vec![v - 1, 3],
        mean[12..].to_vec(),
    );
    match BodyModel::from_safetensors(&short) {
        Err(ModelFileError::File(TensorError::Mismatch { name, .. })) => assert_eq!(name, "mean"),
        other => panic!("{:?}", other.err()),
    }
    // The standard deviations as f32 instead of f64.
    let sd = with_tensor(bytes, "shape_sd", Dtype::F32, vec![6], vec![0; 24]);
    match BodyModel::from_safetensors(&sd) {
        Err(ModelFileError::File(TensorError::Mismatch { name, .. })) => {
            assert_eq!(name, "shape_sd")
        }
        other => panic!("{:?}", other.err()),
    }
    // A tensor missing altogether.
    let st = SafeTensors::deserialize(bytes).expect("valid");
    let (_, meta) = SafeTensors::read_metadata(bytes).expect("header");
    let kept: Vec<_> = st
        .tensors()
        .into_iter()
        .filter(|(n, _)| n != "pose_prior_mean")
        .collect();
    let missing = safetensors::serialize(kept, meta.metadata().clone()).expect("serialize");
    match BodyModel::from_safetensors(&missing) {
        Err(ModelFileError::File(TensorError::Missing(name))) => {
            assert_eq!(name, "pose_prior_mean")
        }
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn a_nan_or_an_index_out_of_range_is_an_error() {
    let (model, bytes) = written();
    let mut comps = tensor_bytes(bytes, "components");
    comps[400..404].copy_from_slice(&f32::NAN.to_le_bytes());
    let shape = vec![6, model.vertex_count(), 3];
    let nan = with_tensor(bytes, "components", Dtype::F32, shape, comps);
    match BodyModel::from_safetensors(&nan) {
        Err(ModelFileError::NonFinite(name)) => assert_eq!(name, "components"),
        other => panic!("{:?}", other.err()),
    }
    let mut rot = tensor_bytes(bytes, "rotation_regressor");
    rot[8..16].copy_from_slice(&f64::INFINITY.to_le_bytes());
    let shape = vec![7, model.bone_count(), 3, 3];
    let inf = with_tensor(bytes, "rotation_regressor", Dtype::F64, shape, rot);
    assert!(matches!(
        BodyModel::from_safetensors(&inf),
        Err(ModelFileError::NonFinite(_))
    ));
    let mut faces = tensor_bytes(bytes, "faces");
    faces[0..4].copy_from_slice(&(model.vertex_count() as i32).to_le_bytes());
    let shape = vec![model.triangles().len(), 3];
    let bad = with_tensor(bytes, "faces", Dtype::I32, shape, faces);
    match BodyModel::from_safetensors(&bad) {
        Err(ModelFileError::Invalid { name, .. }) => assert_eq!(name, "faces"),
        other => panic!("{:?}", other.err()),
    }
    let mut parents = tensor_bytes(bytes, "bone_parents");
    parents[4..8].copy_from_slice(&5i32.to_le_bytes());
    let bad = with_tensor(
        bytes,
        "bone_parents",
        Dtype::I32,
        vec![model.bone_count()],
        parents,
    );
    match BodyModel::from_safetensors(&bad) {
        Err(ModelFileError::Invalid { name, .. }) => assert_eq!(name, "bone_parents"),
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn another_format_or_version_is_refused() {
    let (_, bytes) = written();
    for (key, value) in [
        ("format", "npt-anny-kit"),
        ("format_version", "2"),
        ("components", "seven"),
        ("identity_sets", "not json"),
    ] {
        match BodyModel::from_safetensors(&with_metadata(bytes, key, value)) {
            Err(ModelFileError::Metadata(m)) => assert!(m.contains(key), "{key}: {m}"),
            other => panic!("{key}: {:?}", other.err()),
        }
    }
    // A network's weights are not a body model.
    let weights = std::fs::read(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../assets/weights/npt-tiny-maxpool.safetensors"),
    )
    .expect("weights");
    assert!(matches!(
        BodyModel::from_safetensors(&weights),
        Err(ModelFileError::Metadata(_))
    ));
}
