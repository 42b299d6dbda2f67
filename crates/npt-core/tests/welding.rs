//! Welding glTF seams before the network: duplicates of one point get one result, and the
//! statistics match the unsplit mesh.

use glam::Vec3;
use npt_core::reference::CpuReference;
use npt_core::transfer::{transfer_with, TransferOptions};
use npt_core::{ModelConfig, Network, Variant};

fn small_net() -> Network {
    let cfg = ModelConfig {
        variant: Variant::MaxPool,
        encoder_widths: [8, 16, 32],
        decoder_widths: [35, 16, 8],
    };
    Network::random(cfg, 9)
}

#[test]
fn welding_gives_duplicates_one_result_and_matches_the_unsplit_mesh() {
    let mut rng = npt_mesh::random::SplitMix64::new(5);
    let base: Vec<Vec3> = (0..40)
        .map(|_| {
            Vec3::new(
                rng.uniform() as f32,
                rng.uniform() as f32,
                rng.uniform() as f32 * 1.7,
            )
        })
        .collect();
    // The same points with every fourth one repeated at the end, as a glTF UV seam would do.
    let mut split = base.clone();
    split.extend(base.iter().step_by(4));
    let mut be = CpuReference::new(small_net());
    let pose = base.iter().map(|p| *p * 1.1).collect::<Vec<_>>();
    let opts = TransferOptions::default();
    let plain = transfer_with(&mut be, &base, &[&pose], &opts)
        .unwrap()
        .remove(0);
    let welded = transfer_with(&mut be, &split, &[&pose], &opts)
        .unwrap()
        .remove(0);
    assert_eq!(welded.len(), split.len());
    for (k, i) in (0..base.len()).step_by(4).enumerate() {
        assert_eq!(
            welded[base.len() + k],
            welded[i],
            "a copy gets its original's result"
        );
    }
    let err = plain
        .iter()
        .zip(&welded)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0f32, f32::max);
    assert!(err < 1e-5, "welded seams change nothing ({err})");
    let unwelded = transfer_with(
        &mut be,
        &split,
        &[&pose],
        &TransferOptions {
            weld: false,
            ..opts
        },
    )
    .unwrap()
    .remove(0);
    let diff = plain
        .iter()
        .zip(&unwelded)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0f32, f32::max);
    assert!(
        diff > 1e-6,
        "without welding the duplicates shift the statistics ({diff})"
    );
}
