//! Damaged kit files give errors that say what is wrong.

use std::collections::HashMap;
use std::path::PathBuf;

use npt_body::{Kit, KitError};
use npt_core::tensors::TensorError;
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};

fn kit_bytes() -> Vec<u8> {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors");
    std::fs::read(path).expect("committed kit")
}

/// The kit re-serialised with `edit` applied to its tensor list.
fn rewrite<'a>(bytes: &'a [u8], edit: impl FnOnce(&mut Vec<(String, TensorView<'a>)>)) -> Vec<u8> {
    let st = SafeTensors::deserialize(bytes).expect("kit parses");
    let (_, meta) = SafeTensors::read_metadata(bytes).expect("metadata");
    let metadata: Option<HashMap<String, String>> = meta.metadata().clone();
    let mut tensors = st.tensors();
    edit(&mut tensors);
    safetensors::serialize(tensors, metadata).expect("serialise")
}

#[test]
fn truncated_file_is_reported_as_truncated() {
    let bytes = kit_bytes();
    for cut in [4, 100, bytes.len() / 2, bytes.len() - 1] {
        match Kit::from_bytes(&bytes[..cut]) {
            Err(KitError::File(TensorError::Truncated(msg))) => {
                assert!(msg.contains(&cut.to_string()), "{msg}")
            }
            Err(other) => panic!("cut at {cut}: expected Truncated, got {other}"),
            Ok(_) => panic!("cut at {cut}: loaded"),
        }
    }
    // Through the file API too, in a directory removed when `dir` drops.
    let dir = tempfile::Builder::new()
        .prefix("npt-body-truncated-")
        .tempdir()
        .expect("temp dir");
    let path = dir.path().join("kit.safetensors");
    std::fs::write(&path, &bytes[..bytes.len() / 3]).expect("write temp");
    let err = Kit::load(&path).err().expect("truncated kit must not load");
    assert!(err.to_string().contains("truncated"), "{err}");
}

#[test]
fn missing_tensor_is_named() {
    let bytes = rewrite(&kit_bytes(), |t| t.retain(|(name, _)| name != "rest_step"));
    match Kit::from_bytes(&bytes) {
        Err(KitError::File(TensorError::Missing(name))) => assert_eq!(name, "rest_step"),
        Err(other) => panic!("expected MissingTensor, got {other}"),
        Ok(_) => panic!("loaded without rest_step"),
    }
}

#[test]
fn wrong_dtype_or_shape_is_named() {
    let original = kit_bytes();
    let zeros = vec![0u8; 4 * 10];
    let bytes = rewrite(&original, |t| {
        for (name, view) in t.iter_mut() {
            if name == "faces" {
                *view = TensorView::new(Dtype::F32, vec![10], &zeros).expect("view");
            }
        }
    });
    let err = Kit::from_bytes(&bytes)
        .err()
        .expect("bad faces must not load");
    assert!(
        matches!(&err, KitError::File(TensorError::Mismatch { name, .. }) if name == "faces"),
        "{err}"
    );
    assert!(err.to_string().contains("I32"), "{err}");
}

#[test]
fn out_of_range_index_is_named() {
    let original = kit_bytes();
    let st = SafeTensors::deserialize(&original).expect("kit parses");
    let mut parents = st.tensor("bone_parents").expect("parents").data().to_vec();
    parents[4 * 5..4 * 6].copy_from_slice(&7i32.to_le_bytes()); // bone 5's parent after it
    let bytes = rewrite(&original, |t| {
        for (name, view) in t.iter_mut() {
            if name == "bone_parents" {
                *view =
                    TensorView::new(Dtype::I32, vec![parents.len() / 4], &parents).expect("view");
            }
        }
    });
    let err = Kit::from_bytes(&bytes)
        .err()
        .expect("bad parents must not load");
    assert!(err.to_string().contains("bone_parents"), "{err}");
}

#[test]
fn not_a_kit_is_a_metadata_error() {
    let bytes =
        safetensors::serialize(Vec::<(String, TensorView<'_>)>::new(), None).expect("empty");
    assert!(matches!(
        Kit::from_bytes(&bytes),
        Err(KitError::Metadata(_))
    ));
}
