//! `--rigged`: the fit route's result as a skinned glTF with a skeletal animation
//! (`npt_runtime::rigged` makes the joints, `npt_mesh::gltf::skinned_to_gltf_bytes` the file).

use super::{Converter, Layout};
use anyhow::{anyhow, bail, Context, Result};
use npt_body::BodyFit;
use npt_core::correspondence::Correspondence;
use npt_mesh::{extension_of, write_atomic, PoseSequence};
use npt_runtime::pipeline::{Route, Transferred};
use std::path::PathBuf;

/// Influences per vertex a rigged file keeps (two `JOINTS`/`WEIGHTS` sets, the second sparse).
/// The kit's skin has up to 9 (on 2 of its 13,718 vertices; more than 4 on 1,846); over the
/// sample animation the strongest 8, renormalised, move no vertex more than 0.18 mm from the
/// transfer's result, the strongest 4 up to 18.7 mm (3.8% of the vertices over 1 mm;
/// `cargo run --release -p npt-runtime --example rig_influences`, docs/FIT.md "Rigged output").
/// Players that read one set (three.js) use the strongest 4.
pub const RIGGED_INFLUENCES: usize = 8;

/// What [`Converter::write_rigged`] needs of the last transfer: its route, the route's note
/// (why a fit fell back) and the pose fits.
pub(super) struct LastTransfer {
    route: Route,
    note: Option<String>,
    fits: Vec<BodyFit>,
}

impl LastTransfer {
    pub(super) fn of(t: &Transferred) -> Self {
        Self {
            route: t.route,
            note: t.note.clone(),
            fits: t.fits.clone(),
        }
    }

    /// Why this transfer did not take the fit route.
    fn why_not_fit(&self) -> String {
        if let Some(note) = &self.note {
            return note.clone();
        }
        match self.route {
            Route::VertexOrder => {
                "the meshes share a topology, but not the body model's template".into()
            }
            Route::Network => "the pose mesh does not share the identity's topology, and the \
                               body model is fitted to bodies of its own template only"
                .into(),
            _ => "--correspondence chose it".into(),
        }
    }
}

impl Converter {
    /// Refuses `--rigged` before anything is transferred where the fit route cannot run.
    pub(super) fn check_rigged(&self, correspondence: Correspondence) -> Result<()> {
        if !matches!(correspondence, Correspondence::Auto | Correspondence::Fit) {
            bail!(
                "--rigged needs the fit route, which --correspondence {correspondence} leaves out \
                 (use auto or fit)"
            );
        }
        let own = self
            .pipeline
            .route(self.identity.vertex_count(), &self.identity.triangles);
        if !matches!(own, Ok(Route::Fit)) {
            bail!(
                "--rigged needs the fit route, for bodies of the body model's template (kit \
                 bodies, `npt kit pose` exports), and {} ({} vertices) is not one",
                self.identity_path.display(),
                self.identity.vertex_count()
            );
        }
        Ok(())
    }

    /// Writes the last transfer (`frames` results of `seq`) as a rigged glTF at `layout`'s file.
    pub(super) fn write_rigged(
        &self,
        frames: usize,
        seq: &PoseSequence,
        layout: &Layout,
    ) -> Result<Vec<PathBuf>> {
        let path = match layout {
            Layout::File(path) => path,
            Layout::Split { dir, .. } => bail!(
                "{}: --rigged writes one animated .glb or .gltf, not --split frames",
                dir.display()
            ),
        };
        let binary = match extension_of(path).as_str() {
            "glb" => true,
            "gltf" => false,
            _ => bail!("{}: --rigged needs .glb or .gltf output", path.display()),
        };
        let last = self
            .last
            .as_ref()
            .context("--rigged: nothing was transferred")?;
        if last.route != Route::Fit {
            bail!(
                "{}: --rigged needs the fit route, but the transfer took the {} route ({}); \
                 nothing written",
                path.display(),
                last.route.short(),
                last.why_not_fit()
            );
        }
        let fitted = self
            .pipeline
            .fit_transfer()
            .context("--rigged: the fit route left no identity fit")?;
        if last.fits.len() != frames || seq.times.len() != frames {
            bail!(
                "--rigged: {} fits and {} frame times for {frames} results",
                last.fits.len(),
                seq.times.len()
            );
        }
        let name = seq.name.clone().unwrap_or_else(|| "npt_transfer".into());
        let rig = npt_runtime::rigged::rigged(
            fitted,
            &last.fits,
            &seq.times,
            &name,
            RIGGED_INFLUENCES,
            &|p| self.axes_for(p, path),
        )
        .with_context(|| format!("{}: cannot rig the result", path.display()))?;
        let mut base = self.identity.with_positions(rig.rest);
        base.normals = Some(base.compute_normals());
        let compress = self.compression(path, true)?;
        let bytes = npt_mesh::gltf::skinned_to_gltf_bytes(
            &base,
            &rig.skin,
            &rig.animation,
            binary,
            compress,
        )
        .map_err(|e| anyhow!("{}: {e}", path.display()))?;
        write_atomic(path, &bytes).with_context(|| format!("cannot write {}", path.display()))?;
        Ok(vec![path.clone()])
    }
}
