//! Options shared by `npt transfer` and `npt batch`: how meshes are read, normalized and written.

use anyhow::{bail, Context, Result};
use clap::ValueEnum;
use npt_core::transfer::ScaleMode;
use npt_geom::facing::{Facing, FacingChoice};
use npt_mesh::UpAxis;
use npt_mesh::{extension_of, load_gltf, load_mesh, Mesh, SequenceOptions};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Up {
    /// By file type: Y for glTF (the glTF specification), Z for OBJ (npt's samples and the Anny
    /// body kit; Blender writes OBJ Y-up by default, pass `--up y` for such files).
    Auto,
    Y,
    Z,
}

impl Up {
    /// The axis to use for a mesh whose file convention is `natural` (what its loader reported).
    fn resolve(self, natural: UpAxis) -> UpAxis {
        match self {
            Up::Y => UpAxis::Y,
            Up::Z => UpAxis::Z,
            Up::Auto => natural,
        }
    }
}

/// How meshes are brought into the network's frame (Z up, metres, centred) and back.
#[derive(clap::Args, Debug, Clone)]
pub struct FrameArgs {
    /// Up axis of both meshes (each of `--pose-up` / `--identity-up` overrides it for one side).
    #[arg(long, value_enum, default_value = "auto")]
    pub up: Up,
    /// Up axis of the pose source only.
    #[arg(long, value_enum)]
    pub pose_up: Option<Up>,
    /// Up axis of the identity only (the result keeps it).
    #[arg(long, value_enum)]
    pub identity_up: Option<Up>,
    /// Which way both bodies face in their files: "auto" tries the quarter turns about the up axis
    /// and keeps the most plausible one, each side scored by how far its mesh moves when given as
    /// both pose and identity (self-transfer) times how wrong its transfer looks (the pose's: the
    /// result's distance to the pose mesh; the identity's: edge-length distortion against it); or
    /// +z (glTF's front; also the front of Z-up files such as Anny's, once mapped to Y up), -z, +x,
    /// -x. `--pose-facing` / `--identity-facing` override it for one side.
    #[arg(long, default_value = "auto", value_parser = parse_facing, allow_hyphen_values = true)]
    pub facing: FacingChoice,
    /// Facing of the pose source only.
    #[arg(long, value_parser = parse_facing, allow_hyphen_values = true)]
    pub pose_facing: Option<FacingChoice>,
    /// Facing of the identity only.
    #[arg(long, value_parser = parse_facing, allow_hyphen_values = true)]
    pub identity_facing: Option<FacingChoice>,
    /// Scale for the network: "auto" scales meshes whose height is outside 0.5-3 units (cm, mm,
    /// inches) to the training height of 1.7 m; "fit" always does; "none" never; or a factor
    /// such as 0.01. Results are scaled back into the identity's units.
    #[arg(long, default_value = "auto", value_parser = parse_scale)]
    pub scale: ScaleMode,
    /// Do not merge vertices at identical positions (glTF seams) before the network.
    #[arg(long)]
    pub no_weld: bool,
}

fn parse_facing(s: &str) -> Result<FacingChoice, String> {
    match s {
        "auto" => Ok(FacingChoice::Auto),
        f => Facing::parse(f)
            .map(FacingChoice::Fixed)
            .ok_or_else(|| format!("{f:?} is not auto, +z, -z, +x or -x")),
    }
}

fn parse_scale(s: &str) -> Result<ScaleMode, String> {
    match s {
        "auto" => Ok(ScaleMode::Auto),
        "fit" => Ok(ScaleMode::Fit),
        "none" => Ok(ScaleMode::None),
        f => match f.parse::<f32>() {
            Ok(x) if x.is_finite() && x > 0.0 => Ok(ScaleMode::Factor(x)),
            _ => Err(format!("{f:?} is not auto, fit, none or a positive factor")),
        },
    }
}

impl FrameArgs {
    /// The identity's up axis (results are in the identity's frame), given its file's convention.
    pub fn identity_axis(&self, natural: UpAxis) -> UpAxis {
        self.identity_up.unwrap_or(self.up).resolve(natural)
    }

    /// `--pose-up`/`--up` when they name an axis (`None`: each pose file's own convention).
    pub fn pose_up_forced(&self) -> Option<UpAxis> {
        match self.pose_up.unwrap_or(self.up) {
            Up::Y => Some(UpAxis::Y),
            Up::Z => Some(UpAxis::Z),
            Up::Auto => None,
        }
    }

    pub fn identity_facing(&self) -> FacingChoice {
        self.identity_facing.unwrap_or(self.facing)
    }

    pub fn pose_facing(&self) -> FacingChoice {
        self.pose_facing.unwrap_or(self.facing)
    }
}

/// Which mesh and which stretch of an animation a pose source gives.
#[derive(clap::Args, Debug, Clone)]
pub struct SourceArgs {
    /// glTF mesh of the pose source, by name or index (default: the one with the most vertices).
    #[arg(long)]
    pub mesh: Option<String>,
    /// glTF mesh of the identity, by name or index.
    #[arg(long)]
    pub identity_mesh: Option<String>,
    /// Animation of a glTF pose source, by name or index (default: the first, when it has any).
    #[arg(long)]
    pub animation: Option<String>,
    /// Frames per second at which the animation is sampled.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Start of the sampled stretch, seconds (default: the animation's first key).
    #[arg(long)]
    pub start: Option<f32>,
    /// End of the sampled stretch, seconds (default: the animation's last key).
    #[arg(long)]
    pub end: Option<f32>,
}

impl SourceArgs {
    pub fn sequence_options(&self) -> SequenceOptions {
        SequenceOptions {
            mesh: self.mesh.clone(),
            animation: self.animation.clone(),
            fps: Some(self.fps),
            start: self.start,
            end: self.end,
        }
    }

    /// For one pose source: glTF-only options given with another file type are a mistake to
    /// report, not to ignore (`npt batch` mixes file types, so there they apply where they fit).
    pub fn check_pose_source(&self, path: &Path) -> Result<()> {
        if matches!(extension_of(path).as_str(), "gltf" | "glb") {
            return Ok(());
        }
        let given: Vec<&str> = [
            ("--mesh", self.mesh.is_some()),
            ("--animation", self.animation.is_some()),
            ("--start", self.start.is_some()),
            ("--end", self.end.is_some()),
        ]
        .into_iter()
        .filter_map(|(flag, set)| set.then_some(flag))
        .collect();
        if !given.is_empty() {
            bail!(
                "{} only appl{} to glTF pose sources; {} is not one",
                given.join(", "),
                if given.len() == 1 { "ies" } else { "y" },
                path.display()
            );
        }
        Ok(())
    }

    pub fn load_identity(&self, path: &Path) -> Result<Mesh> {
        let m = match (&self.identity_mesh, extension_of(path).as_str()) {
            (Some(sel), "gltf" | "glb") => load_gltf(path, Some(sel)),
            (Some(_), _) => bail!("--identity-mesh only applies to glTF files"),
            _ => load_mesh(path),
        };
        m.context("cannot read the identity mesh")
    }
}
