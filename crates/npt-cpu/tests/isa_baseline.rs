//! The parity checks with the element-wise kernels capped at baseline (one process per level, since the
//! level is read once).

mod common;

#[test]
fn baseline_kernels_match_reference() {
    common::capped_isa_matches_reference("baseline");
}
