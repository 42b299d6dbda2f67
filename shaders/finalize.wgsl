// Merges the per-chunk Welford partials of each (mesh, channel) into mean and 1/sqrt(var + 1e-5)
// (biased variance, InstanceNorm1d's eps).

// Mirrored field for field by FinalizeParams in crates/npt-gpu/src/params.rs.
struct FinalizeParams {
    channels: u32,
    meshes: u32,
    chunks: u32,
    chunk_cols: u32,
    total_cols: u32,
    verts: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> p: FinalizeParams;
@group(0) @binding(1) var<storage, read> parts: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> stats: array<vec2<f32>>; // [mesh, channel]: mean, 1/std

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= p.meshes * p.channels) {
        return;
    }
    let mesh = i / p.channels;
    let c = i % p.channels;
    let m0 = mesh * p.verts;
    let m1 = m0 + p.verts;
    var acc = vec3<f32>(0.0);
    for (var k = 0u; k < p.chunks; k++) {
        let c0 = k * p.chunk_cols;
        let c1 = min(c0 + p.chunk_cols, p.total_cols);
        // Only chunks that hold columns of this mesh wrote a partial for it.
        if (c0 < m1 && m0 < c1) {
            acc = merge(acc, parts[(k * p.meshes + mesh) * p.channels + c].xyz);
        }
    }
    let var_biased = acc.z / max(acc.x, 1.0);
    stats[i] = vec2<f32>(acc.y, inverseSqrt(var_biased + 1e-5));
}
