//! The CPU reference against PyTorch's golden vectors.

use npt_core::golden::{GoldenCase, CASES};
use npt_core::reference::forward_one;
use npt_core::testing::max_abs_err;

#[test]
fn reference_matches_pytorch() {
    for name in CASES {
        let case = GoldenCase::load(name).unwrap();
        assert_eq!(
            case.poses.len(),
            case.outputs.len(),
            "{name}: poses vs outputs"
        );
        for (pose, want) in case.poses.iter().zip(&case.outputs) {
            let got = forward_one(
                &case.weights.network,
                &case.identity,
                pose,
                case.resample_seed,
            );
            let err = max_abs_err(&got, want);
            assert!(err <= 1e-4, "{name}: max abs err {err}");
            assert!(
                want.iter().any(|p| p.length() > 1e-2),
                "{name}: golden output is ~0"
            );
        }
    }
}
