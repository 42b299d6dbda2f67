//! glTF 2.0 (.gltf / .glb): static meshes, skinned or morphing animations sampled into pose
//! sequences, and writers for static results, morph-target animations and skinned meshes with a
//! skeletal animation (`write_skinned`).

mod accessors;
mod anim;
mod images;
mod morph;
mod read;
mod scene;
mod write;
mod write_sequence;
mod write_skinned;

pub use anim::{
    list_animations, load_gltf_pose_source, load_gltf_sequence, parse_gltf_sequence, AnimationInfo,
    MAX_FRAMES, MAX_FRAME_VERTICES,
};
pub use read::{list_meshes, load_gltf, parse_gltf, MeshInfo};
pub use write::{to_gltf_bytes, Compression, GltfBuilder};
pub use write_sequence::sequence_to_gltf_bytes;
pub use write_skinned::{skinned_to_gltf_bytes, Joint, JointAnimation, Skin};

use super::MeshError;
use std::path::{Path, PathBuf};

/// `gltf::Gltf::from_slice`, minus its panics (found by `cargo fuzz`): gltf-json 1.4's validation
/// indexes the accessor list with a primitive's POSITION index before checking it, and the
/// gltf crate unwraps fields the spec requires but validation does not check (animation channel
/// targets, image sources).
fn parse_validated(bytes: &[u8]) -> Result<gltf::Gltf, String> {
    let raw = gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| e.to_string())?;
    let mut root = raw.document.into_json();
    let accessors = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            for (semantic, index) in &prim.attributes {
                if index.value() >= accessors {
                    let name = match semantic {
                        gltf::json::validation::Checked::Valid(s) => format!("{s:?}"),
                        gltf::json::validation::Checked::Invalid => "(unknown)".into(),
                    };
                    return Err(format!(
                        "mesh {m} primitive {p}: attribute {name} uses accessor {}, the file has {accessors}",
                        index.value()
                    ));
                }
            }
        }
    }
    // gltf-json validates an animation's samplers but not its channels' targets, which the
    // gltf crate then unwraps.
    for (a, anim) in root.animations.iter().enumerate() {
        for (c, ch) in anim.channels.iter().enumerate() {
            if ch.target.node.value() >= root.nodes.len() {
                return Err(format!(
                    "animation {a} channel {c} targets node {}, the file has {}",
                    ch.target.node.value(),
                    root.nodes.len()
                ));
            }
            if matches!(ch.target.path, gltf::json::validation::Checked::Invalid) {
                return Err(format!(
                    "animation {a} channel {c} targets an unknown property"
                ));
            }
        }
    }
    // gltf::Image::source() unwraps these (spec requirements that validation does not check).
    for (i, img) in root.images.iter().enumerate() {
        match (&img.buffer_view, &img.mime_type, &img.uri) {
            (Some(_), None, _) => {
                return Err(format!("image {i} is in a bufferView but has no mimeType"))
            }
            (None, _, None) => return Err(format!("image {i} has neither a uri nor a bufferView")),
            _ => {}
        }
    }
    // npt reads KHR_mesh_quantization's attribute types itself (accessors.rs); gltf-json's
    // validation would refuse the file for requiring an extension it does not know.
    root.extensions_required
        .retain(|e| e != "KHR_mesh_quantization");
    let document = gltf::Document::from_json(root).map_err(|e| e.to_string())?;
    Ok(gltf::Gltf {
        document,
        blob: raw.blob,
    })
}

/// A parsed document with its buffers resolved.
pub(crate) struct Source {
    pub doc: gltf::Document,
    pub buffers: Vec<gltf::buffer::Data>,
    pub path: PathBuf,
}

impl Source {
    pub fn read(path: &Path) -> Result<Self, MeshError> {
        let bytes = std::fs::read(path).map_err(|source| MeshError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&bytes, path)
    }

    /// Parses glTF/GLB bytes; external buffers are resolved next to `path`.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self, MeshError> {
        if let Some(header) = bytes.get(..12).filter(|h| h.starts_with(b"glTF")) {
            let declared = u32::from_le_bytes([header[8], header[9], header[10], header[11]]);
            if (declared as usize) > bytes.len() {
                return Err(MeshError::parse(
                    path,
                    format!(
                        "truncated GLB: the header says {declared} bytes, the file has {}",
                        bytes.len()
                    ),
                ));
            }
        }
        let g = parse_validated(bytes)
            .map_err(|e| MeshError::parse(path, format!("invalid glTF: {e}")))?;
        for b in g.document.buffers() {
            if let gltf::buffer::Source::Uri(uri) = b.source() {
                if !uri.starts_with("data:") {
                    let file = path
                        .parent()
                        .unwrap_or(Path::new(""))
                        .join(images::percent_decode(uri));
                    if !file.exists() {
                        return Err(MeshError::invalid(
                            path,
                            format!(
                                "buffer {} is stored in {uri:?}, which does not exist (looked for {})",
                                b.index(),
                                file.display()
                            ),
                        ));
                    }
                }
            }
        }
        let buffers = gltf::import_buffers(&g.document, path.parent(), g.blob.clone())
            .map_err(|e| MeshError::parse(path, format!("cannot load glTF buffers: {e}")))?;
        // import_buffers checks declared lengths for external files but a GLB chunk may be short.
        for b in g.document.buffers() {
            let have = buffers.get(b.index()).map_or(0, |d| d.0.len());
            if have < b.length() {
                return Err(MeshError::invalid(
                    path,
                    format!(
                        "buffer {} holds {have} bytes but declares {}",
                        b.index(),
                        b.length()
                    ),
                ));
            }
        }
        Ok(Self {
            doc: g.document,
            buffers,
            path: path.to_path_buf(),
        })
    }

    pub fn buffer(&self, b: gltf::Buffer) -> Option<&[u8]> {
        self.buffers.get(b.index()).map(|d| &d.0[..])
    }

    pub fn invalid(&self, message: impl Into<String>) -> MeshError {
        MeshError::invalid(&self.path, message)
    }
}
