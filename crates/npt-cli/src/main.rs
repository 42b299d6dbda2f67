//! `npt`: transfer the pose of one human mesh onto another body (Neural Pose Transfer, CVPR 2020).

mod backend;
mod commands;
mod convert;
mod options;
mod progress;
mod report;
mod warnings;
mod weights;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "npt",
    version,
    about = "Neural Pose Transfer: put the identity mesh's body into the pose mesh's pose",
    long_about = "Neural Pose Transfer (Wang et al., CVPR 2020) on any GPU through wgpu, or on the CPU.\n\
                  The pose mesh and the identity mesh need no correspondence and may have any vertex \
                  order; the result has the identity's vertices, faces and UVs, in the pose.",
    after_help = "Examples:\n  npt transfer --pose assets/samples/pose.obj --identity assets/samples/identity.obj -o out.obj\n  npt transfer --pose assets/samples/pose_animation.glb --identity assets/samples/identity.obj -o animated.glb\n  npt batch --identity assets/samples/identity.obj --poses poses/ -o out/ --shard 0/4\n  npt info assets/weights/npt-mid-maxpool.safetensors\n  npt eval --json\n  npt bench --config paper --vertices 6890 --batch 1 --json"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    Transfer(commands::transfer::Args),
    Batch(commands::batch::Args),
    Info(commands::info::Args),
    Eval(commands::eval::Args),
    Bench(commands::bench::Args),
    Kit(commands::kit::Args),
    /// List the GPU adapters wgpu can see, best first (the first is what `--backend gpu` takes).
    #[command(
        after_help = "Examples:\n  npt adapters\n  npt transfer --adapter nvidia ...   # pick one by a substring of its name\n  WGPU_BACKEND=vulkan npt adapters     # only Vulkan adapters"
    )]
    Adapters,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Transfer(a) => commands::transfer::run(a),
        Command::Batch(a) => commands::batch::run(a),
        Command::Info(a) => commands::info::run(a),
        Command::Eval(a) => commands::eval::run(a),
        Command::Bench(a) => commands::bench::run(a),
        Command::Kit(a) => commands::kit::run(a),
        Command::Adapters => commands::adapters(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
