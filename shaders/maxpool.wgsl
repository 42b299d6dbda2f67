// Max-pool variant: the encoder's last activation, relu(IN(x)), max-pooled over each mesh's vertices.
// After the ReLU every value is >= 0, where the ordering of f32 bit patterns as u32 matches the
// ordering of the floats, so chunks and workgroups combine with a plain atomicMax.

// Mirrored field for field by MaxpoolParams in crates/npt-gpu/src/params.rs.
struct MaxpoolParams {
    channels: u32,
    cols: u32,
    col_offset: u32,
    verts: u32,
    first_mesh: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> p: MaxpoolParams;
@group(0) @binding(1) var<storage, read> x: array<f32>;                 // [channels, cols]
@group(0) @binding(2) var<storage, read> stats: array<vec2<f32>>;       // [mesh, channel]
@group(0) @binding(3) var<storage, read_write> pooled: array<atomic<u32>>; // [mesh, channel], zeroed

var<workgroup> smax: array<f32, 256>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let c = wg.x;
    let mesh = p.first_mesh + wg.y;
    let seg_start = max(mesh * p.verts, p.col_offset) - p.col_offset;
    let seg_end = min((mesh + 1u) * p.verts, p.col_offset + p.cols) - p.col_offset;
    let s = stats[mesh * p.channels + c];
    var m = 0.0;
    for (var i = seg_start + t; i < seg_end; i += 256u) {
        m = max(m, (x[c * p.cols + i] - s.x) * s.y);
    }
    smax[t] = m;
    workgroupBarrier();
    for (var k = 128u; k > 0u; k >>= 1u) {
        if (t < k) {
            smax[t] = max(smax[t], smax[t + k]);
        }
        workgroupBarrier();
    }
    if (t == 0u) {
        atomicMax(&pooled[mesh * p.channels + c], bitcast<u32>(smax[0]));
    }
}
