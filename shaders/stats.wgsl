// Instance-norm statistics, numerically stable: each thread runs Welford's update over a strided part
// of one (mesh, channel) row segment in this chunk, then the workgroup merges partial (n, mean, M2)
// triples with Chan's formula. finalize.wgsl merges the per-chunk partials of a mesh into mean and 1/std.

// Mirrored field for field by StatsParams in crates/npt-gpu/src/params.rs.
struct StatsParams {
    channels: u32,
    cols: u32,
    col_offset: u32,
    verts: u32,
    first_mesh: u32, // mesh of this chunk's first column; workgroup y walks the meshes it overlaps
    slot: u32,       // chunk index
    meshes: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> p: StatsParams;
@group(0) @binding(1) var<storage, read> x: array<f32>;                  // [channels, cols]
@group(0) @binding(2) var<storage, read_write> partial: array<vec4<f32>>; // [chunk, mesh, channel]

var<workgroup> sn: array<f32, 256>;
var<workgroup> smean: array<f32, 256>;
var<workgroup> sm2: array<f32, 256>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let c = wg.x;
    let mesh = p.first_mesh + wg.y;
    let seg_start = max(mesh * p.verts, p.col_offset) - p.col_offset;
    let seg_end = min((mesh + 1u) * p.verts, p.col_offset + p.cols) - p.col_offset;
    var n = 0.0;
    var mean = 0.0;
    var m2 = 0.0;
    for (var i = seg_start + t; i < seg_end; i += 256u) {
        let v = x[c * p.cols + i];
        n += 1.0;
        let d = v - mean;
        mean += d / n;
        m2 += d * (v - mean);
    }
    sn[t] = n;
    smean[t] = mean;
    sm2[t] = m2;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if (t < s) {
            let r = merge(vec3<f32>(sn[t], smean[t], sm2[t]), vec3<f32>(sn[t + s], smean[t + s], sm2[t + s]));
            sn[t] = r.x;
            smean[t] = r.y;
            sm2[t] = r.z;
        }
        workgroupBarrier();
    }
    if (t == 0u) {
        partial[(p.slot * p.meshes + mesh) * p.channels + c] = vec4<f32>(sn[0], smean[0], sm2[0], 0.0);
    }
}
