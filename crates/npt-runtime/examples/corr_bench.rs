//! Times one forward pass of the correspondence network (default architecture, corr-v2; random weights) on a body-sized
//! point cloud with the native CPU engine and the WGSL engine (whatever adapter wgpu picks; lavapipe
//! on a machine without a GPU), and PyTorch's forward pass on the same size in the same run:
//!
//!     cargo run --release -p npt-runtime --example corr_bench -- [VERTICES] [REPEATS] [PYTHON]
//!
//! Defaults: 13,718 vertices (the kit's body mesh), 5 repeats after one warm-up (medians),
//! `training/.venv/bin/python` for PyTorch (run from the workspace root), default widths.

use npt_core::corr::{CorrBackend, CorrConfig, CorrNetwork};
use npt_core::resample::body_cloud;
use npt_runtime::{open_corr_backend, BackendKind};
use std::process::Command;
use std::time::Instant;

fn median_ms(be: &mut dyn CorrBackend, mesh: &[glam::Vec3], repeats: usize) -> f64 {
    be.canonical(&[mesh]).expect("warm-up");
    let mut t: Vec<f64> = (0..repeats)
        .map(|_| {
            let t0 = Instant::now();
            be.canonical(&[mesh]).expect("forward");
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let vertices: usize = args.first().map_or(Ok(13_718), |s| s.parse())?;
    let repeats: usize = args.get(1).map_or(Ok(5), |s| s.parse())?.max(1);
    // Absolute, since PyTorch runs in `training/` (not canonicalized: the venv's python is a link).
    let python = std::env::current_dir()?.join(
        args.get(2)
            .map_or("training/.venv/bin/python", String::as_str),
    );
    let config = CorrConfig::default();
    let net = CorrNetwork::random(config, 1);
    let mesh = body_cloud(vertices, 2);
    println!(
        "{} {:?}, V={vertices}: {} MACs/vertex as written, {} that change the output",
        config.architecture,
        config.widths,
        config.macs_per_vertex(),
        config.live_macs_per_vertex()
    );
    for kind in [BackendKind::Cpu, BackendKind::Gpu] {
        let mut be = open_corr_backend(kind, None, &net, None)?;
        let ms = median_ms(be.as_mut(), &mesh, repeats);
        println!("{:<60} {ms:>9.1} ms", be.describe());
    }
    let out = Command::new(&python)
        .current_dir("training")
        .args(["-m", "npt_train.bench_corr_torch", "--vertices"])
        .arg(vertices.to_string())
        .args(["--threads", "2", "--repeats"])
        .arg(repeats.to_string())
        .output();
    match out {
        Ok(o) if o.status.success() => print!("{}", String::from_utf8_lossy(&o.stdout)),
        Ok(o) => eprintln!(
            "PyTorch bench failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => eprintln!("cannot run {}: {e}", python.display()),
    }
    Ok(())
}
