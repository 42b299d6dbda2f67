//! Pictures that cannot go stale: `docs/figures.json` (written by `cargo xtask screenshots`)
//! records the SHA-256 of every picture made from the shipped default model and of every file it
//! was made from. Once the shipped weights (or the kit) change, or a picture is replaced by hand,
//! this fails until the pictures are made again.

use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn manifest() -> serde_json::Value {
    let path = root().join("docs/figures.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e}; run `cargo xtask screenshots`", path.display()));
    serde_json::from_str(&text).expect("docs/figures.json is not JSON")
}

/// Each recorded file's hash against the file as it is now; the names of those that differ.
fn changed(section: &serde_json::Value) -> Vec<String> {
    let entries = section.as_object().expect("a map of path -> SHA-256");
    assert!(!entries.is_empty(), "nothing recorded");
    entries
        .iter()
        .filter(|(path, sha)| {
            let bytes = std::fs::read(root().join(path))
                .unwrap_or_else(|e| panic!("{path}: {e}; run `cargo xtask screenshots`"));
            sha.as_str() != Some(hex(&bytes).as_str())
        })
        .map(|(path, _)| path.clone())
        .collect()
}

#[test]
fn the_pictures_were_made_from_the_shipped_model() {
    let m = manifest();
    let inputs = changed(&m["inputs"]);
    assert!(
        inputs.is_empty(),
        "{inputs:?} changed since the pictures were made: run `cargo xtask screenshots`"
    );
    let figures = changed(&m["figures"]);
    assert!(
        figures.is_empty(),
        "{figures:?} are not the pictures `cargo xtask screenshots` made: run it again"
    );
}

#[test]
fn the_record_covers_the_models_the_binaries_embed() {
    // The copies built into the binaries are what the pictures must show, whatever the record's
    // list of inputs says.
    let m = manifest();
    for e in [
        &npt_runtime::EMBEDDED_WEIGHTS,
        &npt_runtime::EMBEDDED_CORR_WEIGHTS,
    ] {
        let key = format!("assets/weights/{}", e.name);
        assert_eq!(
            m["inputs"][&key].as_str(),
            Some(hex(e.bytes).as_str()),
            "{key}: the embedded model is not the one the pictures were made from; run `cargo xtask screenshots`"
        );
    }
    for picture in ["docs/viewer.png", "docs/pairs.png"] {
        assert!(
            m["figures"][picture].is_string(),
            "{picture} is not recorded"
        );
    }
}
