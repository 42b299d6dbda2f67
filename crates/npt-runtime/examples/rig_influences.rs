//! What keeping fewer skin influences per vertex costs a rigged output (`--rigged`): the fit
//! route's result of every frame against linear blend skinning of the identity's rig with each
//! vertex's strongest K influences, renormalised (glTF players read 4 per JOINTS/WEIGHTS set,
//! three.js only the first set):
//!
//!     cargo run --release -p npt-runtime --example rig_influences -- [POSE] [IDENTITY] [FPS]
//!
//! Defaults: the sample animation onto the sample identity at 30 fps.

use npt_core::transfer::TransferOptions;
use npt_mesh::{load_mesh, load_pose_sequence, SequenceOptions, UpAxis};
use npt_runtime::fit_route::{FitStart, FitTransfer};
use std::path::PathBuf;
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let pose = PathBuf::from(
        args.first()
            .map_or("assets/samples/pose_animation.glb", String::as_str),
    );
    let identity = PathBuf::from(
        args.get(1)
            .map_or("assets/samples/identity.obj", String::as_str),
    );
    let fps: f32 = args.get(2).map_or(Ok(30.0), |s| s.parse())?;
    let seq = load_pose_sequence(
        &pose,
        &SequenceOptions {
            fps: Some(fps),
            ..Default::default()
        },
    )?;
    let id = load_mesh(&identity)?;
    let opts = TransferOptions {
        identity_up: UpAxis::of_file(&identity),
        pose_up: seq.up,
        ..TransferOptions::default()
    };
    let model = npt_runtime::load_body_model(&npt_runtime::resolve_body_model(None))?;
    // A body of the template (the sample identity): its vertex order is the fit's start.
    let fitted = FitTransfer::new(
        Arc::clone(&model),
        &id.positions,
        &id.triangles,
        FitStart::TemplateOrder,
        &opts,
    )?;
    let rig = fitted.rig()?;
    let place = fitted.placement();
    let counts: Vec<usize> = rig.influences().iter().map(Vec::len).collect();
    println!(
        "{}: {} vertices, influences per vertex: max {}, more than 4 on {}, more than 8 on {}",
        identity.display(),
        counts.len(),
        counts.iter().max().unwrap_or(&0),
        counts.iter().filter(|&&c| c > 4).count(),
        counts.iter().filter(|&&c| c > 8).count()
    );
    let strongest = |k: usize| -> Vec<Vec<(u16, f32)>> {
        rig.influences()
            .iter()
            .map(|inf| {
                let mut v = inf.clone();
                v.sort_by(|a, b| b.1.total_cmp(&a.1));
                v.truncate(k);
                let sum: f32 = v.iter().map(|x| x.1).sum();
                v.iter().map(|&(j, w)| (j, w / sum)).collect()
            })
            .collect()
    };
    let ks = [1usize, 2, 3, 4, 8, 9];
    let sets: Vec<_> = ks.iter().map(|&k| strongest(k)).collect();
    // Per K: largest and summed distance (metres), and vertices (of all frames) over 1 mm.
    let mut stats = vec![(0.0f64, 0.0f64, 0usize); ks.len()];
    for frame in &seq.frames {
        let (want, fit) =
            fitted.transfer(frame, &id.triangles, FitStart::TemplateOrder, None, &opts)?;
        let frames = rig.joint_frames(fitted.model(), &fit.fit)?;
        for (s, inf) in stats.iter_mut().zip(&sets) {
            let got = place.from_network(&rig.skin(&frames, inf));
            for (a, b) in got.iter().zip(&want) {
                let d = f64::from(a.distance(*b));
                s.0 = s.0.max(d);
                s.1 += d;
                s.2 += usize::from(d > 1e-3);
            }
        }
    }
    let n = (seq.frames.len() * id.positions.len()) as f64;
    println!(
        "{} frames of {} at {fps} fps; distance to the fit route's result:",
        seq.frames.len(),
        pose.display()
    );
    for (k, s) in ks.iter().zip(&stats) {
        println!(
            "  strongest {k}: max {:.3} mm, mean {:.4} mm, {:.3}% of vertices over 1 mm",
            s.0 * 1e3,
            s.1 / n * 1e3,
            s.2 as f64 / n * 100.0
        );
    }
    Ok(())
}
