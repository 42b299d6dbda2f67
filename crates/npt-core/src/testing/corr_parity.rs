//! Checks every correspondence-network engine must pass, written once over `dyn CorrBackend` (as
//! [`super::parity`] is for NPT): each engine's test file expands [`crate::corr_backend_parity_tests`]
//! with a constructor for its own engine. Failures panic with the case named: callers are tests.

use super::{max_abs_err, max_rel_err};
use crate::corr::{canonical_one, CorrArchitecture, CorrBackend, CorrConfig, CorrNetwork};
use crate::resample::body_cloud as cloud;
use glam::Vec3;
use npt_mesh::random::SplitMix64;

/// Builds an engine for a network.
pub type MakeCorr<'a> = dyn FnMut(&CorrNetwork) -> Box<dyn CorrBackend> + 'a;

/// Widths that are a multiple of no tile, SIMD vector or reduction depth: below and above a 64-row
/// tile, reductions of 3, 17, 40, 70 and 65 channels. corr-v1 (the golden file `corr_awkward`'s).
pub fn awkward() -> CorrConfig {
    CorrConfig::v1(AWKWARD_WIDTHS)
}

/// [`awkward`]'s widths in corr-v2 (the golden file `corr_v2_awkward`'s): pooled codes of 67 and 33
/// channels into 70 and 65.
pub fn awkward_v2() -> CorrConfig {
    CorrConfig::v2(AWKWARD_WIDTHS)
}

const AWKWARD_WIDTHS: [usize; 7] = [17, 40, 67, 70, 33, 65, 19];

/// [`awkward`] or [`awkward_v2`].
pub fn awkward_of(architecture: CorrArchitecture) -> CorrConfig {
    CorrConfig {
        architecture,
        widths: AWKWARD_WIDTHS,
    }
}

/// Every mesh's output within `tol` (relative to its largest coordinate) of the f64 reference.
pub fn matches_reference(
    backend: &mut dyn CorrBackend,
    net: &CorrNetwork,
    meshes: &[Vec<Vec3>],
    tol: f32,
) {
    let refs: Vec<&[Vec3]> = meshes.iter().map(|m| m.as_slice()).collect();
    let got = backend.canonical(&refs).expect("canonical");
    assert_eq!(got.len(), meshes.len(), "one output per mesh");
    for (k, (g, m)) in got.iter().zip(meshes).enumerate() {
        let want = canonical_one(net, m);
        let err = max_rel_err(g, &want);
        assert!(
            err <= tol,
            "mesh {k} ({} vertices): rel err {err} ({})",
            m.len(),
            backend.describe()
        );
    }
}

/// Meshes of different, awkward vertex counts in one call (the fewest the network accepts, fewer
/// than one tile, several tiles with a ragged one), and two of one count beside each other.
pub fn awkward_sizes(make: &mut MakeCorr) {
    awkward_sizes_of(make, CorrArchitecture::V1);
}

/// [`awkward_sizes`] in corr-v2: every mesh has its own pooled codes, batched or not.
pub fn awkward_sizes_v2(make: &mut MakeCorr) {
    awkward_sizes_of(make, CorrArchitecture::V2);
}

fn awkward_sizes_of(make: &mut MakeCorr, architecture: CorrArchitecture) {
    let net = CorrNetwork::random(awkward_of(architecture), 7);
    let mut backend = make(&net);
    let meshes: Vec<Vec<Vec3>> = [4, 37, 1001, 301, 301, 63]
        .iter()
        .enumerate()
        .map(|(k, &v)| cloud(v, 10 + k as u64))
        .collect();
    matches_reference(backend.as_mut(), &net, &meshes, 1e-4);
}

/// The widths `CorrNet` trains with (corr-v1), at a vertex count that is a multiple of no tile.
pub fn default_widths(make: &mut MakeCorr) {
    default_widths_of(make, CorrArchitecture::V1);
}

/// [`default_widths`] in corr-v2 (`CorrNet`'s default).
pub fn default_widths_v2(make: &mut MakeCorr) {
    default_widths_of(make, CorrArchitecture::V2);
}

fn default_widths_of(make: &mut MakeCorr, architecture: CorrArchitecture) {
    let config = CorrConfig {
        architecture,
        ..CorrConfig::default()
    };
    let net = CorrNetwork::random(config, 3);
    let mut backend = make(&net);
    matches_reference(backend.as_mut(), &net, &[cloud(203, 5)], 1e-4);
}

/// Every layer but the last is per vertex and InstanceNorm and max-pool ignore order: reordering
/// the vertices reorders the output the same way.
pub fn vertex_order_permutes_output(make: &mut MakeCorr) {
    vertex_order_permutes_output_of(make, CorrArchitecture::V1);
}

/// [`vertex_order_permutes_output`] in corr-v2.
pub fn vertex_order_permutes_output_v2(make: &mut MakeCorr) {
    vertex_order_permutes_output_of(make, CorrArchitecture::V2);
}

fn vertex_order_permutes_output_of(make: &mut MakeCorr, architecture: CorrArchitecture) {
    let net = CorrNetwork::random(awkward_of(architecture), 11);
    let mesh = cloud(257, 2);
    let perm = SplitMix64::new(5).permutation(mesh.len());
    let shuffled: Vec<_> = perm.iter().map(|&i| mesh[i as usize]).collect();
    let mut backend = make(&net);
    let a = backend.canonical(&[&mesh]).expect("canonical").remove(0);
    let b = backend
        .canonical(&[&shuffled])
        .expect("canonical")
        .remove(0);
    let a_perm: Vec<_> = perm.iter().map(|&i| a[i as usize]).collect();
    let err = max_rel_err(&b, &a_perm);
    assert!(err <= 1e-5, "{err}");
}

/// Calls that reuse buffers or plans sized by earlier calls give the same answer again, and a mesh
/// in a call with others gets what it gets alone.
pub fn repeated_calls_are_deterministic(make: &mut MakeCorr) {
    repeated_calls_are_deterministic_of(make, CorrArchitecture::V1);
}

/// [`repeated_calls_are_deterministic`] in corr-v2: a mesh batched with another of its vertex count
/// keeps its own pooled codes.
pub fn repeated_calls_are_deterministic_v2(make: &mut MakeCorr) {
    repeated_calls_are_deterministic_of(make, CorrArchitecture::V2);
}

fn repeated_calls_are_deterministic_of(make: &mut MakeCorr, architecture: CorrArchitecture) {
    let net = CorrNetwork::random(awkward_of(architecture), 2);
    let mut backend = make(&net);
    let (m1, m2) = (cloud(400, 2), cloud(400, 3));
    let a = backend.canonical(&[&m1, &m2]).expect("canonical");
    let b = backend.canonical(&[&m2]).expect("canonical");
    // A larger call in between grows the buffers; the smaller one must still read only its own.
    let _ = backend.canonical(&[&cloud(900, 4)]).expect("canonical");
    let a2 = backend.canonical(&[&m1, &m2]).expect("canonical");
    assert_eq!(a, a2, "replaying a call is deterministic");
    let err = max_rel_err(&a[1], &b[0]);
    assert!(
        err <= 1e-4,
        "a mesh differs from the same mesh run alone: {err}"
    );
    assert_ne!(a[0], a[1]);
}

/// Outputs of the PyTorch module (tests/data/golden_corr_*, corr-v1 and corr-v2), within 1e-4.
pub fn golden_parity_with_pytorch(make: &mut MakeCorr) {
    for name in crate::corr::golden::CORR_CASES {
        let case = crate::corr::golden::CorrGoldenCase::load(name).expect("golden case");
        let mut backend = make(&case.weights.network);
        let refs: Vec<&[Vec3]> = case.meshes.iter().map(|p| p.as_slice()).collect();
        let got = backend.canonical(&refs).expect("canonical");
        assert_eq!(got.len(), case.outputs.len());
        for (k, (g, want)) in got.iter().zip(&case.outputs).enumerate() {
            let err = max_abs_err(g, want);
            assert!(
                err <= 1e-4,
                "{name} mesh {k} ({} vertices): max abs err {err} ({})",
                want.len(),
                backend.describe()
            );
        }
    }
}

/// No meshes, an empty mesh, too few vertices, NaN or infinite coordinates: errors naming the mesh,
/// not panics or garbage; the engine still works afterwards. Both architectures.
pub fn bad_inputs_are_errors(make: &mut MakeCorr) {
    for architecture in CorrArchitecture::ALL {
        bad_inputs_are_errors_of(make, architecture);
    }
}

fn bad_inputs_are_errors_of(make: &mut MakeCorr, architecture: CorrArchitecture) {
    let net = CorrNetwork::random(awkward_of(architecture), 1);
    let mut backend = make(&net);
    let good = cloud(50, 1);
    let err = |b: &mut dyn CorrBackend, meshes: &[&[Vec3]]| match b.canonical(meshes) {
        Ok(_) => panic!("{} meshes: expected an error", meshes.len()),
        Err(e) => e.to_string(),
    };
    assert!(err(backend.as_mut(), &[]).contains("no meshes"));
    let e = err(backend.as_mut(), &[&good, &[]]);
    assert!(e.contains("mesh 1") && e.contains("no vertices"), "{e}");
    let e = err(backend.as_mut(), &[&good[..2]]);
    assert!(e.contains("mesh 0") && e.contains("at least"), "{e}");
    for bad_value in [f32::NAN, f32::INFINITY] {
        let mut bad = good.clone();
        bad[3].y = bad_value;
        let e = err(backend.as_mut(), &[&good, &bad]);
        assert!(e.contains("mesh 1") && e.contains("non-finite"), "{e}");
    }
    let ok = backend
        .canonical(&[&good])
        .expect("a good mesh after bad ones");
    let err = max_rel_err(&ok[0], &canonical_one(&net, &good));
    assert!(err <= 1e-4, "{err}");
}

/// Expands, in an engine's test file, to one `#[test]` per shared check above (named as the check),
/// each building its engine with `$make: fn(&CorrNetwork) -> Box<dyn CorrBackend>`.
#[macro_export]
macro_rules! corr_backend_parity_tests {
    ($make:path) => {
        $crate::corr_backend_parity_tests!(@each $make;
            awkward_sizes, default_widths, vertex_order_permutes_output,
            repeated_calls_are_deterministic, golden_parity_with_pytorch, bad_inputs_are_errors,
            awkward_sizes_v2, default_widths_v2, vertex_order_permutes_output_v2,
            repeated_calls_are_deterministic_v2);
    };
    (@each $make:path; $($check:ident),*) => {
        $(
            #[test]
            fn $check() {
                $crate::testing::corr_parity::$check(&mut $make);
            }
        )*
    };
}
