//! Times the CPU engine on random weights: paper and slim configs, V = 6890 and 27554, batch 1 and 8.
//!
//! `cargo run --release -p npt-cpu --example cpu_timing -- [paper|slim] [instance-norm|maxpool]
//! [--runs N] [--threads N] [--chunk N] [--verts V,V] [--batch B,B]`
//!
//! Each configuration runs in its own child process. Prints the median of N timed runs (after one
//! warm-up), GFLOP/s as 2 * MACs/vertex * V * B per second, CPU time per run (all threads together;
//! on a shared machine it shows the work when wall time includes waiting for a core), and the peak
//! resident memory of that process from the engine's first run on (inputs and engine included).

use glam::Vec3;
use npt_core::resample::body_cloud as cloud;
use npt_core::{Backend, ModelConfig, Network, Variant};
use npt_cpu::{CpuEngine, CpuOptions};
use std::time::Instant;

/// Linux only: `VmHWM` (peak RSS) of this process in MiB.
fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// User + system CPU seconds of this process so far (clock ticks of `/proc/self/stat`, assumed
/// 100 per second): on a shared machine, CPU time per run shows the work even when wall time
/// includes waiting for a core.
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn reset_peak_rss() {
    // Writing 5 to clear_refs resets VmHWM to the current RSS (Linux >= 4.0), so the peak covers
    // the engine's runs only, plus what the process already holds; harmless elsewhere.
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

fn list(arg: Option<String>) -> Result<Vec<usize>, String> {
    let arg = arg.ok_or("missing value")?;
    arg.split(',')
        .map(|s| s.parse().map_err(|e| format!("{s:?}: {e}")))
        .collect()
}

/// Times one configuration in this process and prints its row.
fn time_one(
    cfg_name: &str,
    variant: Variant,
    v: usize,
    b: usize,
    runs: usize,
    opts: &CpuOptions,
) -> Result<(), String> {
    let cfg = match cfg_name {
        "paper" => ModelConfig::paper(variant),
        _ => ModelConfig::slim(variant),
    };
    let net = Network::random(cfg, 1);
    let id = cloud(v, 1);
    let poses: Vec<Vec<Vec3>> = (0..b).map(|i| cloud(v, 10 + i as u64)).collect();
    let refs: Vec<&[Vec3]> = poses.iter().map(|p| p.as_slice()).collect();
    let mut engine = CpuEngine::new(&net, opts.clone()).map_err(|e| e.to_string())?;
    // The caller's copy of the weights is not the engine's memory: leave it out of the peak.
    drop(net);
    reset_peak_rss();
    engine.forward(&id, &refs).map_err(|e| e.to_string())?;
    let cpu0 = cpu_seconds();
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        engine.forward(&id, &refs).map_err(|e| e.to_string())?;
        times.push(t.elapsed().as_secs_f64());
    }
    let cpu_ms = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => (b - a) / runs as f64 * 1e3,
        _ => f64::NAN,
    };
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let flops = 2.0 * cfg.macs_per_vertex() as f64 * (v * b) as f64;
    println!(
        "{:<6} {:<13} {:>6} {:>3} {:>10.1} {:>8.1} {:>8.0} {:>9.0}  {}",
        cfg_name,
        variant.as_str(),
        v,
        b,
        median * 1e3,
        flops / median / 1e9,
        cpu_ms,
        peak_rss_mib().unwrap_or(f64::NAN),
        engine.describe()
    );
    Ok(())
}

fn main() -> Result<(), String> {
    let mut configs: Vec<String> = Vec::new();
    let mut variants: Vec<Variant> = Vec::new();
    let mut runs = 3usize;
    let mut opts = CpuOptions::default();
    let mut verts = vec![6890, 27554];
    let mut batches = vec![1, 8];
    let mut one = false;
    let mut forwarded: Vec<String> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "paper" | "slim" => configs.push(a),
            "--one" => one = true,
            "--runs" | "--threads" | "--chunk" => {
                let val = args.next();
                let n = list(val.clone())?[0];
                match a.as_str() {
                    "--runs" => runs = n.max(1),
                    "--threads" => opts.threads = Some(n),
                    _ => opts.chunk_rows = n,
                }
                forwarded.extend([a, val.unwrap_or_default()]);
            }
            "--verts" => verts = list(args.next())?,
            "--batch" => batches = list(args.next())?,
            v => variants.push(v.parse()?),
        }
    }
    if configs.is_empty() {
        configs = vec!["paper".into(), "slim".into()];
    }
    if variants.is_empty() {
        variants = vec![Variant::InstanceNorm, Variant::MaxPool];
    }
    if one {
        return time_one(&configs[0], variants[0], verts[0], batches[0], runs, &opts);
    }
    println!(
        "{:<6} {:<13} {:>6} {:>3} {:>10} {:>8} {:>8} {:>9}  engine",
        "config", "variant", "V", "B", "median ms", "GFLOP/s", "cpu ms", "peak MiB"
    );
    // One child process per configuration, so each peak RSS is that configuration's alone.
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    for cfg in &configs {
        for &variant in &variants {
            for &v in &verts {
                for &b in &batches {
                    let status = std::process::Command::new(&exe)
                        .args(["--one", cfg, variant.as_str()])
                        .args(["--verts", &v.to_string(), "--batch", &b.to_string()])
                        .args(&forwarded)
                        .status()
                        .map_err(|e| e.to_string())?;
                    if !status.success() {
                        return Err(format!("{cfg} {variant} V={v} B={b} failed: {status}"));
                    }
                }
            }
        }
    }
    Ok(())
}
