//! `npt kit`: look inside the body kit and export posed bodies as meshes.

use anyhow::{bail, Context, Result};
use npt_body::{Keyframe, Kit, PoseRef, PoseSet};
use npt_mesh::UpAxis;
use npt_mesh::{extension_of, save_mesh, write_atomic};
use std::path::PathBuf;

/// Inspect the Anny body kit or export one of its bodies in one of its poses.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  npt kit info\n  npt kit pose --identity 20 --pose unseen:3 -o body.obj\n  npt kit pose --identity 5 -o rest.glb   # rest shape, no pose
  npt kit animate --identity 22 --poses seen:0,unseen:7,seen:3 -o moves.glb"
)]
pub struct Args {
    #[command(subcommand)]
    pub command: KitCommand,
    /// Body kit file; default: the first found of $NPT_KIT, $NPT_HOME/anny_kit.safetensors,
    /// beside the executable, the data folder (npt info names it), ./assets/kit/.
    #[arg(long, global = true)]
    pub kit: Option<PathBuf>,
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
    /// Write identity N as a rigged, skinned glTF animated through poses (SET:INDEX,SET:INDEX,...),
    /// one key every `--seconds-per-pose`, interpolated: a pose source for `npt transfer`.
    Animate {
        #[arg(long)]
        identity: usize,
        #[arg(long)]
        poses: String,
        #[arg(long, default_value_t = 1.0)]
        seconds_per_pose: f32,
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
    let path = npt_runtime::locate_kit(a.kit.as_deref())?;
    let kit =
        Kit::load(&path).with_context(|| format!("cannot load body kit {}", path.display()))?;
    match a.command {
        KitCommand::Info => {
            println!(
                "{}: {} vertices, {} triangles, {} bones, {} identities",
                path.display(),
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
            // The kit is Z up; glTF is Y up by specification.
            UpAxis::Z.points_for_output(&mut mesh.positions, &output);
            mesh.normals = Some(mesh.compute_normals());
            save_mesh(&mesh, &output)
                .with_context(|| format!("cannot write {}", output.display()))?;
            println!(
                "wrote {} ({} vertices)",
                output.display(),
                mesh.vertex_count()
            );
        }
        KitCommand::Animate {
            identity,
            poses,
            seconds_per_pose,
            output,
        } => {
            let keys = poses
                .split(',')
                .enumerate()
                .map(|(k, p)| {
                    Ok(Keyframe {
                        time: k as f32 * seconds_per_pose,
                        pose: parse_pose(p.trim())?,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            if !(seconds_per_pose.is_finite() && seconds_per_pose > 0.0) {
                bail!("--seconds-per-pose must be positive");
            }
            let binary = match extension_of(&output).as_str() {
                "glb" => true,
                "gltf" => false,
                _ => bail!(
                    "{}: a rigged animation is written as .glb or .gltf",
                    output.display()
                ),
            };
            let name = output
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "poses".into());
            let bytes = kit.skinned_gltf(identity, &keys, &name, binary)?;
            write_atomic(&output, &bytes)
                .with_context(|| format!("cannot write {}", output.display()))?;
            println!(
                "wrote {} (identity {identity}, {} bones, {} keys over {:.1} s)",
                output.display(),
                kit.bone_count(),
                keys.len(),
                (keys.len() - 1) as f32 * seconds_per_pose
            );
        }
    }
    Ok(())
}
