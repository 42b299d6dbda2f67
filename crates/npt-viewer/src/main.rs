//! `npt-viewer`: the desktop viewer.

use clap::Parser;
use npt_core::correspondence::Correspondence;
use npt_viewer::{SampleChoice, Settings, ViewerApp, ViewerOptions, WorkerConfig};
use std::path::PathBuf;

/// Desktop viewer for Neural Pose Transfer: load a pose mesh and an identity mesh (or kit samples)
/// and see the identity's body in the pose, live.
#[derive(Parser, Debug)]
#[command(
    version,
    after_help = "Examples:\n  npt-viewer\n  npt-viewer --sample random\n  npt-viewer --pose pose.obj --identity body.glb\n  npt-viewer --sample 3 --screenshot docs/viewer.png   # save a PNG once the result shows, then exit"
)]
struct Args {
    /// Pose mesh (OBJ, glTF, GLB).
    #[arg(long)]
    pose: Option<PathBuf>,
    /// Identity mesh (OBJ, glTF, GLB).
    #[arg(long)]
    identity: Option<PathBuf>,
    /// Animated pose source (skinned glTF with an animation).
    #[arg(long)]
    animation: Option<PathBuf>,
    /// Start with a body-kit pair: `random` or a benchmark pair number.
    #[arg(long)]
    sample: Option<SampleChoice>,
    /// Seed of "random pair".
    #[arg(long, default_value_t = 2020)]
    seed: u64,
    /// Body kit file; default: the first found of $NPT_KIT, $NPT_HOME/anny_kit.safetensors,
    /// beside the executable, the data folder (`npt info` names it), ./assets/kit/.
    #[arg(long)]
    kit: Option<PathBuf>,
    /// Weights file (default: the shipped model, built into the binary).
    #[arg(long, env = "NPT_WEIGHTS")]
    weights: Option<PathBuf>,
    /// What runs the network.
    #[arg(long, value_enum, default_value_t = npt_runtime::BackendKind::Auto, env = "NPT_BACKEND")]
    backend: npt_runtime::BackendKind,
    /// GPU adapter for the network, by a substring of its name.
    #[arg(long, env = "NPT_ADAPTER")]
    adapter: Option<String>,
    /// Where the identity's vertices are on the pose mesh, as `npt transfer --correspondence`:
    /// auto, index, learned, best or none (also in the side panel).
    #[arg(long, default_value = "auto", value_parser = parse_correspondence)]
    correspondence: Correspondence,
    /// Correspondence network for the learned route (safetensors); default: the shipped one
    /// (`assets/weights/npt-corr.safetensors`, built into the binary).
    #[arg(long, env = "NPT_CORR_WEIGHTS", value_name = "FILE")]
    corr_weights: Option<PathBuf>,
    /// Start with the error heat map on (kit pairs).
    #[arg(long)]
    heat_map: bool,
    /// Start with colours by vertex index.
    #[arg(long)]
    color_by_index: bool,
    /// Start with the wireframe on.
    #[arg(long)]
    wireframe: bool,
    /// Save a PNG of the window once the first transfer is shown, then exit.
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Window size in points, WIDTHxHEIGHT.
    #[arg(long, default_value = "1440x820", value_parser = parse_size)]
    size: [f32; 2],
}

fn parse_correspondence(s: &str) -> Result<Correspondence, String> {
    Correspondence::parse(s)
        .ok_or_else(|| format!("{s:?} is not auto, index, learned, best or none"))
}

fn parse_size(s: &str) -> Result<[f32; 2], String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("{s:?} is not WIDTHxHEIGHT"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<f32>()
            .ok()
            .filter(|x| *x >= 200.0)
            .ok_or_else(|| format!("{v:?} is not a size of at least 200"))
    };
    Ok([p(w)?, p(h)?])
}

fn main() -> Result<(), eframe::Error> {
    let args = Args::parse();
    let options = ViewerOptions {
        pose: args.pose,
        identity: args.identity,
        animation: args.animation,
        sample: args.sample,
        kit: args.kit,
        worker: WorkerConfig {
            backend: args.backend,
            adapter: args.adapter,
            weights: args.weights,
            corr_weights: args.corr_weights,
            // The built-in body model: the fit route needs no kit (the kit gives the samples).
            body_model: npt_runtime::BodyModelSource::embedded(),
        },
        screenshot: args.screenshot,
        seed: args.seed,
        settings: Settings {
            heat_map: args.heat_map,
            color_by_index: args.color_by_index,
            wireframe: args.wireframe,
            correspondence: args.correspondence,
            ..Settings::default()
        },
    };
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("npt viewer")
            .with_inner_size(args.size)
            .with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "npt-viewer",
        native,
        Box::new(move |cc| Ok(Box::new(ViewerApp::new(cc, options)?))),
    )
}
