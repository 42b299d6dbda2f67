//! `npt info`: what a weights file holds.

use anyhow::{Context, Result};
use npt_core::weights::TensorFile;
use std::path::PathBuf;

/// Print a weights file's architecture, parameter count and metadata.
#[derive(clap::Args, Debug)]
#[command(after_help = "Example:\n  npt info assets/weights/npt-tiny-maxpool.safetensors")]
pub struct Args {
    /// Weights file (safetensors).
    pub weights: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: Args) -> Result<()> {
    let file = TensorFile::read(&a.weights)
        .with_context(|| format!("cannot read {}", a.weights.display()))?;
    let (config, from_meta) = file
        .config(npt_core::Variant::MaxPool)
        .with_context(|| format!("{}", a.weights.display()))?;
    // Validates every tensor's name and shape.
    let weights = npt_core::Weights::from_file(file.clone(), None)
        .with_context(|| format!("{} is not a valid NPT model", a.weights.display()))?;
    let extra = file.unexpected(&config);
    if a.json {
        let v = serde_json::json!({
            "file": a.weights,
            "config": config,
            "config_source": if from_meta { "metadata" } else { "inferred from shapes" },
            "parameters": config.parameter_count(),
            "tensors": config.tensor_shapes().len(),
            "macs_per_vertex": config.macs_per_vertex(),
            "provenance": weights.provenance(),
            "unexpected_tensors": extra,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("file:        {}", a.weights.display());
    println!(
        "variant:     {}{}",
        config.variant,
        if from_meta {
            ""
        } else {
            " (no metadata: assumed)"
        }
    );
    println!("encoder:     3 -> {:?}", config.encoder_widths);
    println!(
        "decoder:     {} -> {:?} -> 3",
        config.bottleneck(),
        config.decoder_widths
    );
    println!(
        "parameters:  {} in {} tensors ({:.1} MiB f32)",
        config.parameter_count(),
        config.tensor_shapes().len(),
        config.parameter_count() as f64 * 4.0 / (1 << 20) as f64
    );
    println!(
        "cost:        {:.2} M multiply-adds per vertex",
        config.macs_per_vertex() as f64 / 1e6
    );
    if let Some(obj) = weights.provenance().as_object() {
        for (k, v) in obj {
            println!("{:<12} {}", format!("{k}:"), v);
        }
    }
    if !extra.is_empty() {
        println!("unused tensors: {}", extra.join(", "));
    }
    Ok(())
}
