//! The correspondence network in npt-core: its f64 reference against PyTorch's golden vectors and the
//! shared engine checks, and its weights files (round trip, inference, and typed errors for what is
//! wrong with one, an NPT file given in its place included).

use glam::Vec3;
use npt_core::corr::golden::{CorrGoldenCase, CORR_CASES};
use npt_core::corr::{
    canonical_one, corr_to_safetensors, network_kind, CorrArchitecture, CorrBackend, CorrConfig,
    CorrNetwork, CorrReference, CorrWeights, NetworkKind,
};
use npt_core::resample::body_cloud as cloud;
use npt_core::tensors::{Tensor, TensorError, TensorFile};
use npt_core::testing::corr_parity::{awkward, awkward_v2};
use npt_core::testing::{max_abs_err, max_rel_err};
use npt_core::weights::{to_safetensors, WeightsError};
use npt_core::{ModelConfig, Network, Variant, Weights};

fn make(net: &CorrNetwork) -> Box<dyn CorrBackend> {
    Box::new(CorrReference::new(net.clone()))
}

npt_core::corr_backend_parity_tests!(make);

#[test]
fn reference_matches_pytorch() {
    for name in CORR_CASES {
        let case = CorrGoldenCase::load(name).unwrap();
        assert_eq!(case.meshes.len(), 3, "{name}");
        for (mesh, want) in case.meshes.iter().zip(&case.outputs) {
            let got = canonical_one(&case.weights.network, mesh);
            let err = max_abs_err(&got, want);
            assert!(
                err <= 1e-4,
                "{name} ({} vertices): max abs err {err}",
                mesh.len()
            );
            assert!(
                want.iter().any(|p| p.length() > 1e-1),
                "{name}: golden output is ~0"
            );
        }
        assert!(case.weights.config_from_metadata);
        let want = if *name == "corr_v2_awkward" {
            awkward_v2()
        } else {
            awkward()
        };
        assert_eq!(*case.weights.config(), want, "{name}");
        assert_eq!(
            case.weights.network.globals.is_some(),
            *name == "corr_v2_awkward"
        );
        assert!(case
            .weights
            .unexpected
            .iter()
            .all(|n| n.starts_with("golden.")));
    }
}

/// What the fast engines rely on: the pooled vectors reach the output only as per-channel constants
/// in front of an InstanceNorm, so conv3, conv5 and the pooled columns of conv4/conv6 do not matter.
#[test]
fn pooled_vectors_cancel_under_instance_norm() {
    let cfg = awkward();
    let net = CorrNetwork::random(cfg, 4);
    let mut other = CorrNetwork::random(cfg, 5);
    let [_, w2, _, w4, ..] = cfg.widths;
    for (k, local) in [
        (0, 3),
        (1, cfg.widths[0]),
        (3, w2),
        (5, w4),
        (6, cfg.widths[5]),
        (7, cfg.widths[6]),
    ] {
        // Same live parameters: every convolution but conv3/conv5, on its per-vertex inputs.
        let (src, dst) = (&net.convs[k], &mut other.convs[k]);
        for o in 0..src.out {
            let row = o * src.inp;
            dst.weight[row..row + local].copy_from_slice(&src.weight[row..row + local]);
        }
        if k == 7 {
            dst.bias.clone_from(&src.bias);
        }
    }
    let mesh = cloud(500, 3);
    let (a, b) = (canonical_one(&net, &mesh), canonical_one(&other, &mesh));
    let err = max_rel_err(&a, &b);
    assert!(err <= 1e-6, "{err}");
    assert!(a.iter().any(|p| p.length() > 0.1));
}

/// corr-v2 puts the pooled codes after the norm: conv3 and conv5, which make them, and the global
/// convolutions, weights and biases, change the output (where in corr-v1 conv3/conv5 cannot).
#[test]
fn v2_pooled_codes_change_the_output() {
    let net = CorrNetwork::random(awkward_v2(), 4);
    let fresh = CorrNetwork::random(awkward_v2(), 5);
    let mesh = cloud(500, 3);
    let base = canonical_one(&net, &mesh);
    assert!(base.iter().any(|p| p.length() > 0.1));
    type Edit = fn(&mut CorrNetwork, &CorrNetwork);
    let edits: [(&str, Edit); 5] = [
        ("conv3.weight", |n, f| {
            n.convs[2].weight.clone_from(&f.convs[2].weight)
        }),
        ("conv5.weight", |n, f| {
            n.convs[4].weight.clone_from(&f.convs[4].weight)
        }),
        ("global4.weight", |n, f| {
            if let (Some(g), Some(h)) = (&mut n.globals, &f.globals) {
                g[0].weight.clone_from(&h[0].weight);
            }
        }),
        ("global4.bias", |n, f| {
            if let (Some(g), Some(h)) = (&mut n.globals, &f.globals) {
                g[0].bias.clone_from(&h[0].bias);
            }
        }),
        ("global6.weight", |n, f| {
            if let (Some(g), Some(h)) = (&mut n.globals, &f.globals) {
                g[1].weight.clone_from(&h[1].weight);
            }
        }),
    ];
    for (name, edit) in edits {
        let mut other = net.clone();
        edit(&mut other, &fresh);
        assert_ne!(other, net, "{name}");
        let err = max_abs_err(&canonical_one(&other, &mesh), &base);
        assert!(err > 1e-2, "{name} does not reach the output: {err}");
    }
    // In corr-v1, conv3 only feeds a pooled vector that the norm cancels.
    let v1 = CorrNetwork::random(awkward(), 4);
    let mut other = v1.clone();
    other.convs[2]
        .weight
        .clone_from(&CorrNetwork::random(awkward(), 5).convs[2].weight);
    let err = max_rel_err(&canonical_one(&other, &mesh), &canonical_one(&v1, &mesh));
    assert!(err <= 1e-6, "{err}");
}

/// What the fast engines rely on in corr-v2: the biases of conv1..conv7 still feed an InstanceNorm
/// and cancel (the global convolutions' biases do not, see above).
#[test]
fn v2_biases_before_a_norm_cancel() {
    let net = CorrNetwork::random(awkward_v2(), 4);
    let fresh = CorrNetwork::random(awkward_v2(), 9);
    let mut other = net.clone();
    for k in 0..7 {
        other.convs[k].bias.clone_from(&fresh.convs[k].bias);
    }
    let mesh = cloud(300, 6);
    let err = max_rel_err(&canonical_one(&other, &mesh), &canonical_one(&net, &mesh));
    assert!(err <= 1e-6, "{err}");
}

const SMALL_WIDTHS: [usize; 7] = [4, 5, 6, 7, 3, 5, 2];

fn small() -> CorrNetwork {
    CorrNetwork::random(CorrConfig::v1(SMALL_WIDTHS), 1)
}

fn small_v2() -> CorrNetwork {
    CorrNetwork::random(CorrConfig::v2(SMALL_WIDTHS), 1)
}

fn bytes_of(net: &CorrNetwork) -> Vec<u8> {
    corr_to_safetensors(net, &serde_json::json!({"steps": 3}), &[]).unwrap()
}

fn bytes() -> Vec<u8> {
    bytes_of(&small())
}

fn edit_of(
    net: &CorrNetwork,
    f: impl FnOnce(&mut TensorFile),
) -> Result<CorrWeights, WeightsError> {
    let mut file = TensorFile::from_bytes(&bytes_of(net)).unwrap();
    f(&mut file);
    CorrWeights::from_file(file)
}

fn edit(f: impl FnOnce(&mut TensorFile)) -> Result<CorrWeights, WeightsError> {
    edit_of(&small(), f)
}

#[test]
fn weights_round_trip_with_metadata() {
    let w = CorrWeights::from_bytes(&bytes()).unwrap();
    assert!(w.config_from_metadata);
    assert_eq!(w.network, small());
    assert_eq!(w.provenance()["steps"], 3);
    assert!(w.unexpected.is_empty());
    assert_eq!(
        w.metadata["config"],
        r#"{"architecture":"corr-v1","widths":[4,5,6,7,3,5,2]}"#
    );
}

#[test]
fn file_without_metadata_infers_widths() {
    let w = edit(|f| f.metadata.clear()).unwrap();
    assert!(!w.config_from_metadata);
    assert_eq!(w.network, small());
}

#[test]
fn v2_weights_round_trip_and_infer_the_architecture() {
    let w = CorrWeights::from_bytes(&bytes_of(&small_v2())).unwrap();
    assert!(w.config_from_metadata);
    assert_eq!(w.network, small_v2());
    assert!(w.unexpected.is_empty());
    assert_eq!(
        w.metadata["config"],
        r#"{"architecture":"corr-v2","widths":[4,5,6,7,3,5,2]}"#
    );
    // Without metadata, `global4.weight` says corr-v2 (as `corr_train.config_of_state` reads it).
    let w = edit_of(&small_v2(), |f| f.metadata.clear()).unwrap();
    assert!(!w.config_from_metadata);
    assert_eq!(w.config().architecture, CorrArchitecture::V2);
    assert_eq!(w.network, small_v2());
}

#[test]
fn v2_tensors_that_do_not_fit_are_named() {
    // A corr-v2 config needs the global convolutions.
    let e = edit_of(&small_v2(), |f| {
        f.tensors.remove("global6.bias");
    })
    .unwrap_err();
    assert!(
        matches!(&e, WeightsError::File(TensorError::Missing(n)) if n == "global6.bias"),
        "{e}"
    );
    // global4 reads g1 (w3 = 6 channels) into w4 = 7.
    let e = edit_of(&small_v2(), |f| {
        f.tensors.insert(
            "global4.weight".into(),
            Tensor {
                shape: vec![7, 5, 1],
                data: vec![0.0; 35],
            },
        );
    })
    .unwrap_err();
    let s = e.to_string();
    assert!(
        s.contains("global4.weight") && s.contains("[7, 6, 1]"),
        "{s}"
    );
    // conv4 of corr-v2 reads f2 alone (5 channels), so corr-v1's [7, 11, 1] is wrong.
    let e = edit_of(&small(), |f| {
        f.metadata.insert(
            "config".into(),
            r#"{"architecture":"corr-v2","widths":[4,5,6,7,3,5,2]}"#.into(),
        );
    })
    .unwrap_err();
    let s = e.to_string();
    assert!(s.contains("conv4.weight") && s.contains("[7, 5, 1]"), "{s}");
    // A corr-v1 config ignores global tensors, but lists them.
    let mut file = TensorFile::from_bytes(&bytes_of(&small_v2())).unwrap();
    let v1 = TensorFile::from_bytes(&bytes()).unwrap();
    for (name, t) in v1.tensors {
        file.tensors.insert(name, t);
    }
    file.metadata = v1.metadata;
    let w = CorrWeights::from_file(file).unwrap();
    assert_eq!(w.network, small());
    assert_eq!(
        w.unexpected,
        [
            "global4.bias",
            "global4.weight",
            "global6.bias",
            "global6.weight"
        ]
    );
}

#[test]
fn network_check_holds_architecture_and_globals_together() {
    let mut net = small_v2();
    net.globals = None;
    let e = net.check().unwrap_err();
    assert!(e.contains("corr-v2"), "{e}");
    let mut r = CorrReference::new(net);
    let e = r.canonical(&[&cloud(20, 1)]).unwrap_err().to_string();
    assert!(e.contains("corr-v2"), "{e}");
    let mut net = small();
    net.globals = small_v2().globals;
    assert!(net.check().is_err());
    let mut net = small_v2();
    if let Some(g) = &mut net.globals {
        g[1].bias.pop();
    }
    let e = net.check().unwrap_err();
    assert!(e.contains("global6"), "{e}");
}

#[test]
fn missing_tensor_is_named() {
    let e = edit(|f| {
        f.tensors.remove("conv6.bias");
    })
    .unwrap_err();
    assert!(
        matches!(&e, WeightsError::File(TensorError::Missing(n)) if n == "conv6.bias"),
        "{e}"
    );
}

#[test]
fn wrong_shape_is_named() {
    let e = edit(|f| {
        f.tensors.insert(
            "conv4.weight".into(),
            Tensor {
                shape: vec![7, 5, 1],
                data: vec![0.0; 35],
            },
        );
    })
    .unwrap_err();
    let s = e.to_string();
    // conv4 reads [f2, g1]: 5 + 6 channels.
    assert!(
        s.contains("conv4.weight") && s.contains("[7, 11, 1]"),
        "{s}"
    );
    // Without metadata, the widths come from the shapes; a conv that disagrees is named.
    let e = edit(|f| {
        f.metadata.clear();
        f.tensors.insert(
            "conv8.weight".into(),
            Tensor {
                shape: vec![3, 4, 1],
                data: vec![0.0; 12],
            },
        );
    })
    .unwrap_err();
    assert!(e.to_string().contains("conv8.weight"), "{e}");
}

#[test]
fn nan_weights_are_rejected() {
    let e = edit(|f| {
        if let Some(t) = f.tensors.get_mut("conv2.weight") {
            t.data[1] = f32::NAN;
        }
    })
    .unwrap_err();
    assert!(
        matches!(&e, WeightsError::File(TensorError::NonFinite(n)) if n == "conv2.weight"),
        "{e}"
    );
}

#[test]
fn bad_config_metadata_is_reported() {
    for (config, needle) in [
        (r#"{"architecture":"corr-v1","widths":[1,2,3]}"#, "7 widths"),
        (
            r#"{"architecture":"corr-v1","widths":[4,5,6,7,0,5,2]}"#,
            "zero width",
        ),
        (
            r#"{"architecture":"corr-v9","widths":[4,5,6,7,3,5,2]}"#,
            "corr-v9",
        ),
    ] {
        let e = edit(|f| {
            f.metadata.insert("config".into(), config.into());
        })
        .unwrap_err();
        assert!(matches!(e, WeightsError::Metadata(_)), "{e}");
        assert!(e.to_string().contains(needle), "{config}: {e}");
    }
}

fn npt_bytes() -> Vec<u8> {
    let net = Network::random(
        ModelConfig {
            variant: Variant::InstanceNorm,
            encoder_widths: [4, 5, 6],
            decoder_widths: [7, 5, 3],
        },
        1,
    );
    to_safetensors(&net, &serde_json::json!({}), &[]).unwrap()
}

#[test]
fn npt_file_given_as_corr_is_named() {
    let wrong = WeightsError::WrongNetwork {
        expected: NetworkKind::Corr,
        found: NetworkKind::Npt,
    };
    for strip_metadata in [false, true] {
        let mut file = TensorFile::from_bytes(&npt_bytes()).unwrap();
        if strip_metadata {
            file.metadata.clear();
        }
        assert_eq!(network_kind(&file).unwrap(), NetworkKind::Npt);
        let e = CorrWeights::from_file(file).unwrap_err();
        assert!(
            matches!(
                e,
                WeightsError::WrongNetwork {
                    expected: NetworkKind::Corr,
                    found: NetworkKind::Npt
                }
            ),
            "{e}"
        );
        assert_eq!(e.to_string(), wrong.to_string());
        assert!(e.to_string().contains("pose-transfer (NPT)"), "{e}");
    }
}

#[test]
fn corr_file_given_as_npt_is_named() {
    for strip_metadata in [false, true] {
        let mut file = TensorFile::from_bytes(&bytes()).unwrap();
        if strip_metadata {
            file.metadata.clear();
        }
        assert_eq!(network_kind(&file).unwrap(), NetworkKind::Corr);
        let e = Weights::from_file(file, None).unwrap_err();
        assert!(
            matches!(
                e,
                WeightsError::WrongNetwork {
                    expected: NetworkKind::Npt,
                    found: NetworkKind::Corr
                }
            ),
            "{e}"
        );
        assert!(
            e.to_string()
                .contains("holds a correspondence network (corr-v1/corr-v2), not a pose-transfer"),
            "{e}"
        );
    }
    // The golden files too, through the path-taking loader.
    for name in CORR_CASES {
        let path = npt_core::golden::data_dir().join(format!("golden_{name}.safetensors"));
        let e = Weights::load(&path, None).unwrap_err();
        assert!(
            matches!(e, WeightsError::WrongNetwork { .. }),
            "{name}: {e}"
        );
    }
}

#[test]
fn unreadable_files_are_errors() {
    let b = bytes();
    for cut in [0, 7, 100, b.len() - 1] {
        let e = CorrWeights::from_bytes(&b[..cut]).unwrap_err();
        assert!(
            matches!(&e, WeightsError::File(TensorError::Truncated(_))),
            "cut {cut}: {e}"
        );
    }
    let e =
        CorrWeights::load(std::path::Path::new("/nonexistent-npt/corr.safetensors")).unwrap_err();
    assert!(
        matches!(&e, WeightsError::File(TensorError::Io { .. })),
        "{e}"
    );
}

#[test]
fn reference_rejects_bad_meshes() {
    let mut r = CorrReference::new(small());
    let good = cloud(20, 1);
    assert!(r.canonical(&[&good]).is_ok());
    assert!(r.canonical(&[&good, &[Vec3::ZERO; 3]]).is_err());
}
