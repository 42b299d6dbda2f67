//! Opening the correspondence network through the runtime: every backend kind gives an engine whose
//! output matches the f64 reference, and weights files of the wrong kind are named.

use npt_core::corr::{canonical_one, CorrNetwork, NetworkKind};
use npt_core::resample::body_cloud as cloud;
use npt_core::testing::corr_parity::awkward;
use npt_core::testing::max_rel_err;
use npt_core::WeightsError;
use npt_runtime::{load_corr_weights, open_corr_backend, BackendKind, RuntimeError};

#[test]
fn every_kind_matches_the_reference() {
    let net = CorrNetwork::random(awkward(), 4);
    let meshes = [cloud(37, 1), cloud(300, 2)];
    let refs: Vec<&[glam::Vec3]> = meshes.iter().map(|m| m.as_slice()).collect();
    // `gpu` needs an adapter: lavapipe counts, and its absence is a failure, not a skip.
    for kind in [
        BackendKind::Reference,
        BackendKind::Cpu,
        BackendKind::Gpu,
        BackendKind::Auto,
    ] {
        let mut be =
            open_corr_backend(kind, None, &net, None).unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        let got = be.canonical(&refs).unwrap();
        for (g, m) in got.iter().zip(&meshes) {
            let err = max_rel_err(g, &canonical_one(&net, m));
            assert!(err <= 1e-4, "{kind:?} ({}): {err}", be.describe());
        }
    }
}

#[test]
fn golden_file_loads_and_npt_files_are_named() {
    let data = npt_core::golden::data_dir();
    let w = load_corr_weights(&data.join("golden_corr_awkward.safetensors")).unwrap();
    assert_eq!(w.config().widths, awkward().widths);
    let npt = data.join("golden_maxpool.safetensors");
    match load_corr_weights(&npt) {
        Err(RuntimeError::Weights {
            path,
            source:
                WeightsError::WrongNetwork {
                    expected: NetworkKind::Corr,
                    found: NetworkKind::Npt,
                },
        }) => assert_eq!(path, npt),
        Err(e) => panic!("wrong error: {e:?}"),
        Ok(_) => panic!("an NPT file is not a correspondence network"),
    }
}
