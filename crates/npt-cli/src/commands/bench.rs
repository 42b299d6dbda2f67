//! `npt bench`: forward-pass timing on the chosen backend (a benchmark, not a test).

use crate::backend::{self, BackendArgs};
use anyhow::{bail, Result};
use npt_core::{ModelConfig, Network, Variant};
use std::time::Instant;

/// Time the forward pass of a paper-size or slim network (random weights) on random meshes.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  npt bench --config paper --vertices 6890 --batch 1 --json\n  npt bench --config slim --vertices 27554 --batch 8 --backend gpu"
)]
pub struct Args {
    /// Network size: paper (6.05 M parameters) or slim (0.43 M).
    #[arg(long, default_value = "paper")]
    pub config: String,
    #[arg(long, default_value = "instance-norm")]
    pub variant: Variant,
    /// Vertices per mesh (pose and identity alike).
    #[arg(long, default_value_t = 6890)]
    pub vertices: usize,
    /// Pose meshes per forward pass.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Timed runs after one warm-up; the median is reported.
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub backend: BackendArgs,
}

pub fn run(a: Args) -> Result<()> {
    let config = match a.config.as_str() {
        "paper" => ModelConfig::paper(a.variant),
        "slim" => ModelConfig::slim(a.variant),
        other => bail!("unknown config {other:?} (expected paper or slim)"),
    };
    if a.vertices < npt_mesh::MIN_VERTICES || a.batch == 0 || a.repeats == 0 {
        bail!("--vertices, --batch and --repeats must be positive");
    }
    let net = Network::random(config, 1);
    let mut be = backend::open(&a.backend, &net)?;
    let identity = npt_core::resample::body_cloud(a.vertices, 2);
    let poses: Vec<Vec<glam::Vec3>> = (0..a.batch)
        .map(|b| npt_core::resample::body_cloud(a.vertices, 3 + b as u64))
        .collect();
    let refs: Vec<&[glam::Vec3]> = poses.iter().map(|p| p.as_slice()).collect();
    be.forward(&identity, &refs)?; // warm-up: pipelines, plan, buffers
    let mut times = Vec::with_capacity(a.repeats);
    for _ in 0..a.repeats {
        let t = Instant::now();
        be.forward(&identity, &refs)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let flops = 2.0 * config.macs_per_vertex() as f64 * (a.vertices * a.batch) as f64;
    let gflops = flops / (median * 1e-3) / 1e9;
    let kernels = be.kernel_profile(&identity, &refs)?;
    let desc = be.describe();
    let (kind, adapter) = desc.split_once(": ").unwrap_or(("?", desc.as_str()));
    if a.json {
        let v = serde_json::json!({
            "config": a.config, "variant": a.variant, "vertices": a.vertices, "batch": a.batch,
            "backend": kind, "adapter": adapter, "median_ms": median, "min_ms": times[0],
            "repeats": a.repeats, "gflops": gflops, "peak_rss_mb": peak_rss_mb(),
            "kernels_ms": kernels.as_ref().map(|k| k.iter().map(|(l, t)| (l.to_string(), *t)).collect::<std::collections::BTreeMap<_, _>>()),
        });
        println!("{v}");
    } else {
        println!(
            "{} {} V={} B={} on {desc}: median {median:.1} ms (min {:.1}), {gflops:.1} GFLOP/s",
            a.config, a.variant, a.vertices, a.batch, times[0]
        );
        if let Some(k) = kernels {
            let total: f64 = k.iter().map(|(_, t)| t).sum();
            for (label, t) in k {
                println!(
                    "  {label:<11} {t:9.2} ms  {:5.1}%",
                    100.0 * t / total.max(1e-9)
                );
            }
        }
    }
    Ok(())
}

/// Peak resident memory of this process (Linux), in MiB.
pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}
