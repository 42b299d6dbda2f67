//! WGSL sources from the workspace's `shaders/` folder, compiled into the crate.

pub const MATMUL: &str = include_str!("../../../shaders/matmul.wgsl");
pub const MATMUL_ROWS: &str = include_str!("../../../shaders/matmul_rows.wgsl");
pub const STATS: &str = concat!(
    include_str!("../../../shaders/welford.wgsl"),
    include_str!("../../../shaders/stats.wgsl")
);
pub const FINALIZE: &str = concat!(
    include_str!("../../../shaders/welford.wgsl"),
    include_str!("../../../shaders/finalize.wgsl")
);
pub const MAXPOOL: &str = include_str!("../../../shaders/maxpool.wgsl");
pub const CONCAT: &str = include_str!("../../../shaders/concat.wgsl");
pub const POOLED_BIAS: &str = include_str!("../../../shaders/pooled_bias.wgsl");

/// Every shader module as (name, source), for validation.
pub const ALL: &[(&str, &str)] = &[
    ("matmul", MATMUL),
    ("matmul_rows", MATMUL_ROWS),
    ("stats", STATS),
    ("finalize", FINALIZE),
    ("maxpool", MAXPOOL),
    ("concat", CONCAT),
    ("pooled_bias", POOLED_BIAS),
];
