//! Any bytes given to the OBJ reader give a mesh that passes its own checks, or an error; never a
//! panic, and a mesh that is read back is written and read again unchanged in shape.
#![no_main]

use libfuzzer_sys::fuzz_target;
use npt_mesh::parse_obj;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = parse_obj(data, Path::new("fuzz.obj")) {
        assert!(mesh.check().is_ok());
        let text = npt_mesh::to_obj_string(&mesh);
        let again = parse_obj(text.as_bytes(), Path::new("again.obj"))
            .expect("a mesh npt wrote reads back");
        assert_eq!(again.positions.len(), mesh.positions.len());
        assert_eq!(again.triangles, mesh.triangles);
    }
});
