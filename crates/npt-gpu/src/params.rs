//! Per-dispatch parameter blocks: one struct per kernel, each the mirror of the `var<uniform>` struct of
//! the same name in its shader (same fields, order and types), so the bytes the plan writes are the
//! bytes the shader reads. `tests::layouts_match_the_shaders` holds the two sides together.
//!
//! Every field is a `u32` and every block is [`PARAM_BYTES`] long: WGSL lays such a struct out
//! without gaps, and the padding fields round it to the 16-byte multiple a uniform struct needs.

use bytemuck::{Pod, Zeroable};

/// Bytes of one parameter block; all kernels share it, so one uniform buffer holds every dispatch's.
pub const PARAM_BYTES: usize = 32;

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

    /// (name, byte offset) of every member of the shader's uniform struct, which must be called `name`,
    /// hold only `u32`s and be [`PARAM_BYTES`] long.
    fn uniform_fields(source: &str, name: &str) -> Vec<(String, u32)> {
        let module = naga::front::wgsl::parse_str(source).expect("shader parses");
        let (_, var) = module
            .global_variables
            .iter()
            .find(|(_, v)| v.space == naga::AddressSpace::Uniform)
            .expect("shader has a uniform");
        let ty = &module.types[var.ty];
        assert_eq!(ty.name.as_deref(), Some(name), "uniform struct name");
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("{name} is not a struct");
        };
        assert_eq!(*span as usize, PARAM_BYTES, "{name} size");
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
            ),
        ];
        for (source, name, rust) in cases {
            assert_eq!(uniform_fields(source, name), rust, "{name}");
        }
    }
}
