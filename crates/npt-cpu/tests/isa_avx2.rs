//! The parity checks with the element-wise kernels capped at avx2 (one process per level, since the
//! level is read once).

mod common;

#[test]
fn avx2_kernels_match_reference() {
    common::capped_isa_matches_reference("avx2");
}
