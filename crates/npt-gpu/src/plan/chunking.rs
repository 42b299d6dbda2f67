//! How the columns of each space are split into chunks that fit the adapter's limits.

use super::types::Shape;
use npt_core::config::ModelConfig;

/// Columns of one space (pose or identity vertices of every mesh in the batch) split into chunks.
#[derive(Debug, Clone, Copy)]
pub struct Chunking {
    pub total: usize,
    pub chunk: usize,
    pub count: usize,
    /// Vertices per mesh in this space.
    pub verts: usize,
    /// Channels of the widest activation in this space: what bounds the chunk, and every
    /// activation buffer's height.
    pub width: usize,
}

impl Chunking {
    fn new(total: usize, max_chunk: usize, verts: usize, width: usize) -> Self {
        let chunk = max_chunk.min(total).max(1);
        Self {
            total,
            chunk,
            count: total.div_ceil(chunk),
            verts,
            width,
        }
    }
    /// (first column, column count) of chunk `k`.
    pub fn range(&self, k: usize) -> (usize, usize) {
        let s = k * self.chunk;
        (s, self.chunk.min(self.total - s))
    }
    /// (first mesh, mesh count) of the meshes chunk `k` holds columns of.
    pub fn meshes_in(&self, k: usize) -> (usize, usize) {
        let (s, n) = self.range(k);
        let first = s / self.verts;
        let last = (s + n - 1) / self.verts;
        (first, last - first + 1)
    }
}

/// The encoder's (pose vertices) and the decoder's (identity vertices) column spaces.
pub fn spaces(config: &ModelConfig, shape: Shape, limits: Limits) -> (Chunking, Chunking) {
    let [e1, e2, e3] = config.encoder_widths;
    let [d1, d2, d3] = config.decoder_widths;
    let enc_width = e1.max(e2).max(e3);
    let dec_width = config.bottleneck().max(d1).max(d2).max(d3);
    (
        space(shape.batch, shape.pose_verts, enc_width, limits),
        space(shape.batch, shape.identity_verts, dec_width, limits),
    )
}

/// The column space of `batch` meshes of `verts` vertices each, whose widest activation has `width`
/// channels.
pub fn space(batch: usize, verts: usize, width: usize, limits: Limits) -> Chunking {
    let max_chunk = max_chunk_cols(limits, width);
    Chunking::new(batch * verts, max_chunk, verts, width)
}

/// What bounds a chunk's column count on this adapter.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Bytes of one storage binding.
    pub max_binding_bytes: u64,
    /// Workgroups per dispatch dimension: kernels put columns / 64 workgroups on X.
    pub max_groups: u32,
}

/// Columns one workgroup covers along X (matmul tile width, concat's workgroup width).
pub const COLS_PER_GROUP: usize = 64;

/// Largest column count per chunk such that a `width`-channel activation fits one binding and
/// its dispatches stay within the workgroup limit; a multiple of the matmul tile so only the last
/// chunk has a ragged edge.
fn max_chunk_cols(limits: Limits, width: usize) -> usize {
    let by_binding = (limits.max_binding_bytes / (width as u64 * 4)) as usize;
    let by_groups = limits.max_groups.max(1) as usize * COLS_PER_GROUP;
    let cols = by_binding.min(by_groups);
    if cols >= COLS_PER_GROUP {
        cols / COLS_PER_GROUP * COLS_PER_GROUP
    } else {
        cols.max(1)
    }
}
