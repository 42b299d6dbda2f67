// Decoder input for one chunk of identity columns: [pose features (e3 channels), identity xyz (3)].
// Instance-norm variant: identity vertex v of batch item b takes pose feature idx[v] (the identity map
// when vertex counts match), i.e. relu(IN(encoder output)) at pose column b * vp + idx[v]. The encoder
// output may itself be split in chunks, so this runs once per encoder chunk and writes only the columns
// whose source lies in it. Max-pool variant: the pooled feature vector, repeated to every vertex.

// Mirrored field for field by ConcatParams in crates/npt-gpu/src/params.rs.
struct ConcatParams {
    e3: u32,
    cols: u32,
    col_offset: u32,
    vi: u32,
    vp: u32,
    enc_start: u32,
    enc_cols: u32,
    write_fixed: u32, // write identity xyz (and pooled features) in this pass
}

@group(0) @binding(0) var<uniform> p: ConcatParams;
@group(0) @binding(1) var<storage, read> enc: array<f32>;         // [e3, enc_cols]
@group(0) @binding(2) var<storage, read> stats: array<vec2<f32>>; // [pose mesh, e3]
@group(0) @binding(3) var<storage, read> pooled: array<u32>;      // [pose mesh, e3], f32 bits
@group(0) @binding(4) var<storage, read> idx: array<u32>;         // [vi]
@group(0) @binding(5) var<storage, read> ident: array<f32>;       // [vi, 3]
@group(0) @binding(6) var<storage, read_write> out: array<f32>;   // [e3 + 3, cols]

override MAXPOOL: bool = false;

@compute @workgroup_size(64, 4)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = gid.x;
    let c = gid.y;
    if (n >= p.cols || c >= p.e3 + 3u) {
        return;
    }
    let g = p.col_offset + n;
    let b = g / p.vi;
    let v = g - b * p.vi;
    if (c >= p.e3) {
        if (p.write_fixed != 0u) {
            out[c * p.cols + n] = ident[v * 3u + c - p.e3];
        }
        return;
    }
    if (MAXPOOL) {
        if (p.write_fixed != 0u) {
            out[c * p.cols + n] = bitcast<f32>(pooled[b * p.e3 + c]);
        }
        return;
    }
    let src = b * p.vp + idx[v];
    if (src >= p.enc_start && src < p.enc_start + p.enc_cols) {
        let s = stats[b * p.e3 + c];
        out[c * p.cols + n] = max((enc[c * p.enc_cols + src - p.enc_start] - s.x) * s.y, 0.0);
    }
}
