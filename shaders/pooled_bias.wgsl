// corr-v2's pooled code as a bias after an instance norm, folded into the norm's mean. Per mesh, the
// bias is beta = W g + b (a 1x1 convolution of the pooled code g, once per mesh), and
//   relu((x - mean) * rstd + beta) == relu((x - (mean - beta / rstd)) * rstd)    (rstd > 0),
// so rewriting mean in place leaves the consumers' NormRelu prologue (matmul.wgsl) unchanged.
// One thread per (mesh, output channel); runs after finalize.wgsl wrote `stats`.

// Mirrored field for field by PooledBiasParams in crates/npt-gpu/src/params.rs.
struct PooledBiasParams {
    out_ch: u32, // channels of the normalized layer (rows of W)
    in_ch: u32,  // channels of the pooled code (columns of W)
    meshes: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
    _pad3: u32,
    _pad4: u32,
}

@group(0) @binding(0) var<uniform> p: PooledBiasParams;
@group(0) @binding(1) var<storage, read> wb: array<f32>;                // [out, in] weights, then [out] bias
@group(0) @binding(2) var<storage, read> pooled: array<f32>;            // [mesh, in] (maxpool.wgsl's, >= 0)
@group(0) @binding(3) var<storage, read_write> stats: array<vec2<f32>>; // [mesh, out]: mean, 1/std

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= p.meshes * p.out_ch) {
        return;
    }
    let mesh = i / p.out_ch;
    let o = i % p.out_ch;
    var beta = wb[p.out_ch * p.in_ch + o];
    for (var k = 0u; k < p.in_ch; k++) {
        beta += wb[o * p.in_ch + k] * pooled[mesh * p.in_ch + k];
    }
    let s = stats[i];
    stats[i] = vec2<f32>(s.x - beta / s.y, s.y);
}
