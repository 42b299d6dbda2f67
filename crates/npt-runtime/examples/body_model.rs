//! Builds the body model the apps fit (`npt_runtime::fit_route::body_model`) from a body kit and
//! writes it as a body-model file (`cargo xtask body-model` runs this for the shipped one):
//!
//!     cargo run --release -p npt-runtime --example body_model -- [--kit KIT] [--out FILE]
//!         [--command TEXT] [--f16]
//!
//! `--f16` stores the shape components as f16 (half the file), to measure what that costs.

use npt_body::{BodyModel, Kit, Provenance};
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut kit = PathBuf::from("assets/kit/anny_kit.safetensors");
    let mut out = PathBuf::from("assets/weights/npt-body.safetensors");
    let mut command = String::from("cargo run --release -p npt-runtime --example body_model");
    let mut f16 = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--kit" => kit = args.next().ok_or("--kit FILE")?.into(),
            "--out" => out = args.next().ok_or("--out FILE")?.into(),
            "--command" => command = args.next().ok_or("--command TEXT")?,
            "--f16" => f16 = true,
            other => return Err(format!("unknown argument {other:?}").into()),
        }
    }
    let t = Instant::now();
    let kit_data = Kit::load(&kit)?;
    let model = npt_runtime::fit_route::body_model(&kit_data)?;
    let built = t.elapsed().as_secs_f64();
    let provenance = Provenance {
        components_f16: f16,
        ..Provenance::of(&model, &kit_data, &command)
    };
    let bytes = model.to_safetensors(&provenance)?;
    // The file must read back as the model it was made from.
    let back = BodyModel::from_safetensors(&bytes)?;
    let difference = model.max_difference(&back)?;
    npt_mesh::write_atomic(&out, &bytes)?;
    println!(
        "{}: {} bytes, {} components, built from {} in {built:.2} s; read back differs by {difference:.3e}",
        out.display(),
        bytes.len(),
        model.shape_count(),
        kit.display(),
    );
    Ok(())
}
