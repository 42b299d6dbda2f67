//! Per-dispatch parameter blocks: one struct per kernel, each the mirror of the `var<uniform>` struct of
//! the same name in its shader (same fields, order and types), so the bytes the plan writes are the
//! bytes the shader reads. `tests::layouts_match_the_shaders` holds the two sides together.
//!
//! Every field is a `u32` and every block is 32 or 64 bytes long: WGSL lays such a struct out
//! without gaps, and the padding fields round it to the 16-byte multiple a uniform struct needs.

use bytemuck::{Pod, Zeroable};

/// Bytes of the largest parameter block; one uniform buffer holds every dispatch's block, each in a
/// slot at least this long.
pub const PARAM_BYTES: usize = 64;

/// `shaders/matmul.wgsl`: a 1x1 convolution over one chunk of columns.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct MatmulParams {
    pub out_ch: u32,
    pub in_ch: u32,
    pub cols: u32,
    /// Global column of this chunk's first column.
    pub col_offset: u32,
    /// Vertices per mesh in this column space.
    pub verts: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// `shaders/matmul_rows.wgsl`: one (row block, reduction window, mesh segment) of a 1x1 convolution.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct RowsParams {
    pub out_ch: u32,
    pub in_ch: u32,
    pub cols: u32,
    pub col_offset: u32,
    pub verts: u32,
    pub row0: u32,
    pub k0: u32,
    pub kw: u32,
    /// First column (within the chunk) of the mesh segment.
    pub seg0: u32,
    pub seg_cols: u32,
    /// Index of (mesh, k0) in the statistics window.
    pub stats_rem: u32,
    /// 1: first window (adds the bias); 2: last window (applies the epilogue).
    pub flags: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
    pub _pad3: u32,
}

/// `shaders/stats.wgsl`: Welford partials of one chunk's (mesh, channel) rows.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct StatsParams {
    pub channels: u32,
    pub cols: u32,
    pub col_offset: u32,
    pub verts: u32,
    /// Mesh of the chunk's first column.
    pub first_mesh: u32,
    /// Chunk index: where in the partials buffer this chunk writes.
    pub slot: u32,
    /// Meshes in the batch.
    pub meshes: u32,
    pub _pad: u32,
}

/// `shaders/finalize.wgsl`: merges every chunk's partials into mean and 1/std.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct FinalizeParams {
    pub channels: u32,
    pub meshes: u32,
    pub chunks: u32,
    pub chunk_cols: u32,
    pub total_cols: u32,
    pub verts: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

/// `shaders/maxpool.wgsl`: one chunk's part of the per-mesh max-pool.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct MaxpoolParams {
    pub channels: u32,
    pub cols: u32,
    pub col_offset: u32,
    pub verts: u32,
    pub first_mesh: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// `shaders/concat.wgsl`: one (decoder chunk, encoder chunk) pass of the decoder input.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ConcatParams {
    pub e3: u32,
    pub cols: u32,
    pub col_offset: u32,
    /// Identity vertices per mesh.
    pub vi: u32,
    /// Pose vertices per mesh.
    pub vp: u32,
    pub enc_start: u32,
    pub enc_cols: u32,
    /// Non-zero in the one pass that writes identity xyz (and pooled features).
    pub write_fixed: u32,
}

/// `shaders/pooled_bias.wgsl`: corr-v2's per-mesh bias after a norm, folded into its mean.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct PooledBiasParams {
    pub out_ch: u32,
    pub in_ch: u32,
    pub meshes: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
    pub _pad3: u32,
    pub _pad4: u32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shaders;

    /// (name, byte offset) of every field of a parameter struct. The exhaustive pattern makes a field
    /// added on the Rust side a compile error here until it is listed.
    macro_rules! fields {
        ($t:ident { $($f:ident),* $(,)? }) => {{
            let $t { $($f: _),* } = $t::zeroed();
            vec![$((stringify!($f).to_string(), std::mem::offset_of!($t, $f) as u32)),*]
        }};
    }

    /// (name, byte offset) of every member of the shader's uniform struct `name` (at binding 0), which
    /// must hold only `u32`s and be `bytes` long.
    fn uniform_fields(source: &str, name: &str, bytes: usize) -> Vec<(String, u32)> {
        let module = naga::front::wgsl::parse_str(source).expect("shader parses");
        let (_, var) = module
            .global_variables
            .iter()
            .find(|(_, v)| {
                v.space == naga::AddressSpace::Uniform
                    && v.binding.as_ref().is_some_and(|b| b.binding == 0)
            })
            .expect("shader has a uniform at binding 0");
        let ty = &module.types[var.ty];
        assert_eq!(ty.name.as_deref(), Some(name), "uniform struct name");
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("{name} is not a struct");
        };
        assert_eq!(*span as usize, bytes, "{name} size");
        assert!(bytes <= PARAM_BYTES, "{name} fits a parameter slot");
        members
            .iter()
            .map(|m| {
                let field = m.name.clone().unwrap_or_default();
                let inner = &module.types[m.ty].inner;
                assert_eq!(
                    *inner,
                    naga::TypeInner::Scalar(naga::Scalar::U32),
                    "{name}.{field}"
                );
                (field, m.offset)
            })
            .collect()
    }

    #[test]
    fn layouts_match_the_shaders() {
        let cases = [
            (
                shaders::MATMUL_ROWS,
                "RowsParams",
                fields!(RowsParams {
                    out_ch,
                    in_ch,
                    cols,
                    col_offset,
                    verts,
                    row0,
                    k0,
                    kw,
                    seg0,
                    seg_cols,
                    stats_rem,
                    flags,
                    _pad0,
                    _pad1,
                    _pad2,
                    _pad3
                }),
                std::mem::size_of::<RowsParams>(),
            ),
            (
                shaders::MATMUL,
                "MatmulParams",
                fields!(MatmulParams {
                    out_ch,
                    in_ch,
                    cols,
                    col_offset,
                    verts,
                    _pad0,
                    _pad1,
                    _pad2
                }),
                std::mem::size_of::<MatmulParams>(),
            ),
            (
                shaders::STATS,
                "StatsParams",
                fields!(StatsParams {
                    channels,
                    cols,
                    col_offset,
                    verts,
                    first_mesh,
                    slot,
                    meshes,
                    _pad
                }),
                std::mem::size_of::<StatsParams>(),
            ),
            (
                shaders::FINALIZE,
                "FinalizeParams",
                fields!(FinalizeParams {
                    channels,
                    meshes,
                    chunks,
                    chunk_cols,
                    total_cols,
                    verts,
                    _pad0,
                    _pad1
                }),
                std::mem::size_of::<FinalizeParams>(),
            ),
            (
                shaders::MAXPOOL,
                "MaxpoolParams",
                fields!(MaxpoolParams {
                    channels,
                    cols,
                    col_offset,
                    verts,
                    first_mesh,
                    _pad0,
                    _pad1,
                    _pad2
                }),
                std::mem::size_of::<MaxpoolParams>(),
            ),
            (
                shaders::CONCAT,
                "ConcatParams",
                fields!(ConcatParams {
                    e3,
                    cols,
                    col_offset,
                    vi,
                    vp,
                    enc_start,
                    enc_cols,
                    write_fixed
                }),
                std::mem::size_of::<ConcatParams>(),
            ),
            (
                shaders::POOLED_BIAS,
                "PooledBiasParams",
                fields!(PooledBiasParams {
                    out_ch,
                    in_ch,
                    meshes,
                    _pad0,
                    _pad1,
                    _pad2,
                    _pad3,
                    _pad4
                }),
                std::mem::size_of::<PooledBiasParams>(),
            ),
        ];
        for (source, name, rust, bytes) in cases {
            assert_eq!(uniform_fields(source, name, bytes), rust, "{name}");
        }
    }
}
