//! Bad input gives a typed error that names the problem, never a panic.

use glam::Vec3;
use npt_core::backend::check_inputs;
use npt_core::tensors::{Tensor, TensorError, TensorFile};
use npt_core::weights::{to_safetensors, WeightsError};
use npt_core::{ModelConfig, Network, Variant, Weights};

fn small() -> Network {
    Network::random(
        ModelConfig {
            variant: Variant::InstanceNorm,
            encoder_widths: [4, 5, 6],
            decoder_widths: [7, 5, 3],
        },
        1,
    )
}

/// A fresh directory for one test, removed when the returned guard drops.
fn tmpdir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("npt-core-tests-")
        .tempdir()
        .unwrap()
}

#[test]
fn weights_round_trip_with_metadata() {
    let net = small();
    let bytes = to_safetensors(&net, &serde_json::json!({"steps": 3}), &[]).unwrap();
    let w = Weights::from_bytes(&bytes, None).unwrap();
    assert!(w.config_from_metadata);
    assert_eq!(w.network, net);
    assert_eq!(w.provenance()["steps"], 3);
}

#[test]
fn truncated_weights_file_is_reported_as_truncated() {
    let bytes = to_safetensors(&small(), &serde_json::json!({}), &[]).unwrap();
    for cut in [0, 7, 100, bytes.len() - 1] {
        let e = Weights::from_bytes(&bytes[..cut], None).unwrap_err();
        assert!(
            matches!(&e, WeightsError::File(TensorError::Truncated(m)) if m.contains(&cut.to_string())),
            "cut {cut}: {e}"
        );
    }
}

fn edit(f: impl FnOnce(&mut TensorFile)) -> Result<Weights, WeightsError> {
    let bytes = to_safetensors(&small(), &serde_json::json!({}), &[]).unwrap();
    let mut file = TensorFile::from_bytes(&bytes).unwrap();
    f(&mut file);
    Weights::from_file(file, None)
}

#[test]
fn missing_tensor_is_named() {
    let e = edit(|f| {
        f.tensors
            .remove("decoder.spadain_block2.spadain_res.conv_bias.weight");
    })
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("decoder.spadain_block2.spadain_res.conv_bias.weight"),
        "{e}"
    );
}

#[test]
fn wrong_shape_is_named() {
    let e = edit(|f| {
        f.tensors.insert(
            "decoder.conv2.weight".into(),
            Tensor {
                shape: vec![5, 7],
                data: vec![0.0; 35],
            },
        );
    })
    .unwrap_err();
    let s = e.to_string();
    assert!(
        s.contains("decoder.conv2.weight") && s.contains("[5, 7, 1]"),
        "{s}"
    );
}

#[test]
fn nan_weights_are_rejected() {
    let e = edit(|f| {
        if let Some(t) = f.tensors.get_mut("encoder.conv1.bias") {
            t.data[0] = f32::NAN;
        }
    })
    .unwrap_err();
    assert!(
        matches!(e, WeightsError::File(TensorError::NonFinite(ref name)) if name == "encoder.conv1.bias")
    );
}

#[test]
fn bad_config_metadata_is_reported() {
    let e = edit(|f| {
        f.metadata
            .insert("config".into(), "{\"variant\":\"strange\"}".into());
    })
    .unwrap_err();
    assert!(matches!(e, WeightsError::Metadata(_)), "{e}");
}

#[test]
fn file_without_metadata_infers_widths() {
    let w = edit(|f| f.metadata.clear()).unwrap();
    assert!(!w.config_from_metadata);
    assert_eq!(w.config().encoder_widths, [4, 5, 6]);
    assert_eq!(w.config().decoder_widths, [7, 5, 3]);
    assert_eq!(w.config().variant, Variant::MaxPool);
}

#[test]
fn missing_weights_file_names_the_path() {
    let dir = tmpdir();
    let e = Weights::load(&dir.path().join("nope.safetensors"), None).unwrap_err();
    assert!(e.to_string().contains("nope.safetensors"), "{e}");
}

#[test]
fn one_vertex_pose_is_rejected_clearly() {
    let id = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
    let pose = vec![Vec3::ONE];
    let e = check_inputs(&id, &[&pose]).unwrap_err().to_string();
    assert!(e.contains("pose 0") && e.contains("at least"), "{e}");
    let nan = vec![Vec3::ZERO, Vec3::X, Vec3::NAN, Vec3::Z];
    let e = check_inputs(&id, &[&nan]).unwrap_err().to_string();
    assert!(e.contains("non-finite"), "{e}");
}

/// `to_safetensors`'s output with `extra` integer tensors added (as a saved PyTorch state dict
/// can carry), by re-serializing through the safetensors crate.
fn with_int_tensors(extra: &[&str], replace: bool) -> Vec<u8> {
    use safetensors::tensor::TensorView;
    use safetensors::{Dtype, SafeTensors};
    let bytes = to_safetensors(&small(), &serde_json::json!({}), &[]).unwrap();
    let (_, meta) = SafeTensors::read_metadata(&bytes).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let counter = 7i64.to_le_bytes();
    let mut views: Vec<(String, TensorView)> = file
        .tensors()
        .into_iter()
        .filter(|(n, _)| !(replace && extra.contains(&n.as_str())))
        .collect();
    for name in extra {
        views.push((
            name.to_string(),
            TensorView::new(Dtype::I64, vec![1], &counter).unwrap(),
        ));
    }
    safetensors::serialize(views, meta.metadata().clone()).unwrap()
}

#[test]
fn integer_tensors_beside_the_weights_are_listed_not_fatal() {
    let bytes = with_int_tensors(&["decoder.num_batches_tracked"], false);
    let w = Weights::from_bytes(&bytes, None).expect("an extra integer tensor is not an error");
    assert_eq!(w.unexpected, ["decoder.num_batches_tracked"]);
    assert_eq!(*w.config(), small().config);
}

#[test]
fn an_integer_weight_is_a_dtype_error_naming_it() {
    let name = "decoder.conv2.bias";
    let e = Weights::from_bytes(&with_int_tensors(&[name], true), None).unwrap_err();
    assert!(
        matches!(&e, WeightsError::File(TensorError::Dtype { name: n, dtype }) if n == name && dtype == "I64"),
        "{e:?}"
    );
}
