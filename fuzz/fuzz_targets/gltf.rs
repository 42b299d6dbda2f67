//! Any bytes given to the glTF/GLB reader (static mesh and animation sampling) give a mesh or an
//! error, never a panic; a mesh that loads is written as GLB and read back.
#![no_main]

use libfuzzer_sys::fuzz_target;
use npt_mesh::gltf::{parse_gltf, parse_gltf_sequence, Compression};
use npt_mesh::SequenceOptions;
use std::path::Path;

// External buffers resolve next to this path, which does not exist: only embedded data is read.
const PATH: &str = "/nonexistent-npt-fuzz/input.glb";

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = parse_gltf(data, Path::new(PATH), None) {
        assert!(mesh.check().is_ok());
        // Both output encodings: plain floats and KHR_mesh_quantization (what animations default to).
        for compress in [Compression::None, Compression::Quantize] {
            let glb = npt_mesh::gltf::to_gltf_bytes(&mesh, true, compress);
            let again =
                parse_gltf(&glb, Path::new(PATH), None).expect("a mesh npt wrote reads back");
            assert_eq!(again.positions.len(), mesh.positions.len());
        }
    }
    // Few frames, so that long animations do not slow the fuzzer down.
    let opts = SequenceOptions { fps: Some(4.0), end: Some(1.0), start: Some(0.0), ..Default::default() };
    let _ = parse_gltf_sequence(data, Path::new(PATH), &opts);
});
