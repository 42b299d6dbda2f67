//! `npt kit`: look inside the body kit and export posed bodies as meshes.

use anyhow::{bail, Context, Result};
use npt_body::{Kit, PoseRef, PoseSet};
use npt_core::mesh::save_mesh;
use std::path::PathBuf;

/// Inspect the Anny body kit or export one of its bodies in one of its poses.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  npt kit info\n  npt kit pose --identity 20 --pose unseen:3 -o body.obj\n  npt kit pose --identity 5 -o rest.glb   # rest shape, no pose"
)]
pub struct Args {
    #[command(subcommand)]
    pub command: KitCommand,
    /// Body kit file.
    #[arg(long, global = true, default_value = "assets/kit/anny_kit.safetensors")]
    pub kit: PathBuf,
}

#[derive(clap::Subcommand, Debug)]
pub enum KitCommand {
    /// Identity sets, pose sets and benchmark size.
    Info,
    /// Write identity N in a pose (SET:INDEX, sets: seen, unseen, wide_unseen, train_ext) as a mesh.
    Pose {
        #[arg(long)]
        identity: usize,
        /// SET:INDEX; without it the rest shape is written.
        #[arg(long)]
        pose: Option<String>,
        #[arg(short, long)]
        output: PathBuf,
    },
}

pub fn parse_pose(s: &str) -> Result<PoseRef> {
    let (set, idx) = s
        .split_once(':')
        .with_context(|| format!("pose {s:?} is not SET:INDEX"))?;
    let set = PoseSet::from_name(set).with_context(|| {
        format!("unknown pose set {set:?} (seen, unseen, wide_unseen, train_ext)")
    })?;
    let index = idx
        .parse()
        .with_context(|| format!("pose index {idx:?} is not a number"))?;
    Ok(PoseRef::new(set, index))
}

pub fn run(a: Args) -> Result<()> {
    let kit =
        Kit::load(&a.kit).with_context(|| format!("cannot load body kit {}", a.kit.display()))?;
    match a.command {
        KitCommand::Info => {
            println!(
                "{}: {} vertices, {} triangles, {} bones, {} identities",
                a.kit.display(),
                kit.vertex_count(),
                kit.triangles().len(),
                kit.bone_count(),
                kit.identity_count()
            );
            for s in npt_body::IDENTITY_SETS {
                let ids = kit.identity_set(s).unwrap_or_default();
                println!("  identities {s:<10} {:>4}", ids.len());
            }
            for s in PoseSet::ALL {
                println!("  poses      {:<10} {:>4}", s.as_str(), kit.pose_set_len(s));
            }
            println!("  benchmark pairs {}", kit.benchmark().len());
        }
        KitCommand::Pose {
            identity,
            pose,
            output,
        } => {
            if identity >= kit.identity_count() {
                bail!(
                    "identity {identity} out of range (the kit has {})",
                    kit.identity_count()
                );
            }
            let mesh = match pose {
                Some(p) => kit.posed(identity, parse_pose(&p)?)?,
                None => kit.rest(identity)?,
            };
            let mut mesh = mesh;
            mesh.normals = Some(mesh.compute_normals());
            save_mesh(&mesh, &output)
                .with_context(|| format!("cannot write {}", output.display()))?;
            println!(
                "wrote {} ({} vertices)",
                output.display(),
                mesh.vertex_count()
            );
        }
    }
    Ok(())
}
