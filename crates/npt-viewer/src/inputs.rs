//! Where the two input meshes come from: files (dialog, drag-and-drop, typed path) and the body kit.
//!
//! File loads and dialogs run on short-lived threads and report through one channel, so a slow
//! disk, a large glTF or a modal dialog never stalls the UI.

use crate::animation::Sequence;
use npt_mesh::load_mesh;
use npt_mesh::Mesh;
use npt_mesh::UpAxis;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, Sender};

/// Which input a mesh is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    Pose,
    Identity,
}

impl Slot {
    pub fn name(self) -> &'static str {
        match self {
            Slot::Pose => "pose",
            Slot::Identity => "identity",
        }
    }
}

/// A body of the kit: identity `identity` in `pose` (`None`: its rest shape).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KitBody {
    pub identity: usize,
    pub pose: Option<npt_body::PoseRef>,
}

/// One loaded input mesh and where it came from.
#[derive(Debug, Clone)]
pub struct Input {
    pub mesh: Mesh,
    /// Shown above the viewport: file name or kit body.
    pub label: String,
    /// Set for kit bodies: then the ground truth of a transfer is known.
    pub kit: Option<KitBody>,
    /// The file's own up axis, as `npt transfer --up auto` takes it: Y for glTF (the
    /// specification), Z for OBJ (npt's samples, the kit). The UI can override it.
    pub up: UpAxis,
}

impl Input {
    pub fn from_file(path: &Path, mesh: Mesh) -> Self {
        let label = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| path.display().to_string());
        Self {
            mesh,
            label,
            kit: None,
            up: UpAxis::of_file(path),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error(transparent)]
    Mesh(#[from] npt_mesh::MeshError),
}

/// Loads a mesh file, so a bad file becomes a message instead of a later panic: the OBJ and glTF
/// loaders run `Mesh::check` themselves and report a failure as `MeshError::Invalid`.
pub fn load_input(path: &Path) -> Result<Input, InputError> {
    let mesh = load_mesh(path)?;
    Ok(Input::from_file(path, mesh))
}

/// What the loader threads report.
pub enum Loaded {
    Mesh {
        slot: Slot,
        path: PathBuf,
        result: Result<Input, String>,
    },
    Sequence {
        path: PathBuf,
        result: Result<Sequence, String>,
    },
    /// An export finished (the dialog picked `path`, the mesh was written or not).
    Exported {
        path: PathBuf,
        result: Result<(), String>,
    },
    /// A dialog was closed without choosing a file.
    Cancelled,
}

/// Spawns loads and dialogs; the app polls [`Loader::try_recv`] every frame.
pub struct Loader {
    tx: Sender<Loaded>,
    rx: Receiver<Loaded>,
    busy: usize,
    wake: std::sync::Arc<dyn Fn() + Send + Sync>,
}

const MESH_FILTER: &[&str] = &["obj", "gltf", "glb"];

impl Loader {
    pub fn new(wake: impl Fn() + Send + Sync + 'static) -> Self {
        let (tx, rx) = mpsc::channel();
        Self {
            tx,
            rx,
            busy: 0,
            wake: std::sync::Arc::new(wake),
        }
    }

    /// True while a load or dialog is outstanding.
    pub fn busy(&self) -> bool {
        self.busy > 0
    }

    pub fn try_recv(&mut self) -> Option<Loaded> {
        let r = self.rx.try_recv().ok()?;
        self.busy = self.busy.saturating_sub(1);
        Some(r)
    }

    pub fn recv_timeout(&mut self, timeout: std::time::Duration) -> Option<Loaded> {
        let r = self.rx.recv_timeout(timeout).ok()?;
        self.busy = self.busy.saturating_sub(1);
        Some(r)
    }

    fn spawn(&mut self, job: impl FnOnce() -> Loaded + Send + 'static) {
        let tx = self.tx.clone();
        let wake = self.wake.clone();
        self.busy += 1;
        let started = std::thread::Builder::new()
            .name("npt-viewer-load".into())
            .spawn(move || {
                let _ = tx.send(job());
                wake();
            });
        if started.is_err() {
            self.busy -= 1;
        }
    }

    pub fn load_mesh(&mut self, slot: Slot, path: PathBuf) {
        self.spawn(move || {
            let result = load_input(&path).map_err(|e| crate::worker::chain(&e));
            Loaded::Mesh { slot, path, result }
        });
    }

    pub fn load_sequence(&mut self, path: PathBuf) {
        self.spawn(move || {
            let result = crate::animation::load_sequence(&path);
            Loaded::Sequence { path, result }
        });
    }

    /// A sequence computed off the UI thread (the kit pose walk).
    pub fn make_sequence(
        &mut self,
        make: impl FnOnce() -> Result<Sequence, String> + Send + 'static,
    ) {
        self.spawn(move || Loaded::Sequence {
            path: PathBuf::from("kit pose walk"),
            result: make(),
        });
    }

    /// The file dialog, then the load; nothing happens when the dialog is cancelled.
    pub fn pick_mesh(&mut self, slot: Slot) {
        self.spawn(move || {
            let path = rfd::FileDialog::new()
                .set_title(format!("Open the {} mesh", slot.name()))
                .add_filter("Meshes (OBJ, glTF)", MESH_FILTER)
                .pick_file();
            let Some(path) = path else {
                return Loaded::Cancelled;
            };
            let result = load_input(&path).map_err(|e| crate::worker::chain(&e));
            Loaded::Mesh { slot, path, result }
        });
    }

    pub fn pick_sequence(&mut self) {
        self.spawn(move || {
            let path = rfd::FileDialog::new()
                .set_title("Open an animated pose (skinned glTF)")
                .add_filter("glTF", &["gltf", "glb"])
                .pick_file();
            let Some(path) = path else {
                return Loaded::Cancelled;
            };
            let result = crate::animation::load_sequence(&path);
            Loaded::Sequence { path, result }
        });
    }

    /// Save dialog, then `save_mesh` (the format follows the chosen extension).
    pub fn export(&mut self, mesh: Mesh, up: UpAxis, suggested: String) {
        self.spawn(move || {
            let path = rfd::FileDialog::new()
                .set_title("Export the result")
                .add_filter("Wavefront OBJ", &["obj"])
                .add_filter("glTF binary", &["glb"])
                .add_filter("glTF", &["gltf"])
                .set_file_name(suggested)
                .save_file();
            let Some(path) = path else {
                return Loaded::Cancelled;
            };
            let result = export_mesh(&mesh, up, &path);
            Loaded::Exported { path, result }
        });
    }
}

/// Writes the result with normals (viewers and DCC tools shade it right away). As `npt transfer`:
/// glTF files are written Y up (the specification) whatever the identity's axis `up`; OBJ files
/// keep the identity's axes.
pub fn export_mesh(mesh: &Mesh, up: UpAxis, path: &Path) -> Result<(), String> {
    let m = npt_core::transfer::output_mesh(mesh, mesh.positions.clone(), up, path);
    npt_mesh::save_mesh(&m, path).map_err(|e| crate::worker::chain(&e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn export_writes_a_mesh_that_loads_back_and_bad_files_are_errors() {
        let dir = std::env::temp_dir().join(format!("npt-viewer-inputs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let mesh = Mesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
            triangles: vec![[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]],
            ..Mesh::default()
        };
        for ext in ["obj", "glb"] {
            let path = dir.join(format!("result.{ext}"));
            export_mesh(&mesh, UpAxis::Z, &path).expect("export");
            let back = load_input(&path).expect("reload");
            assert_eq!(back.mesh.vertex_count(), 4);
            assert_eq!(back.up, UpAxis::of_file(&path));
            // Z up in the viewer is Y up in a glTF file: +Z (vertex 3) comes back as +Y.
            let top = back.mesh.positions[3];
            let expected = if ext == "glb" { Vec3::Y } else { Vec3::Z };
            assert!((top - expected).length() < 1e-6, "{ext}: {top}");
        }
        let bad = dir.join("bad.obj");
        std::fs::write(&bad, "f 1 2 3\n").expect("write");
        assert!(load_input(&bad).is_err());
        assert!(load_input(&dir.join("missing.obj")).is_err());
        assert!(export_mesh(&mesh, UpAxis::Z, &dir.join("result.txt")).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
