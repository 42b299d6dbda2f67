// 1x1 convolution for software Vulkan (llvmpipe), the same operation as matmul.wgsl:
//   y[o, n] = epilogue(bias[o] + sum_k w[o, k] * prologue(x[k, n]))
// llvmpipe runs 8 invocations per SIMD vector; in Mesa 22.3 a load from a storage buffer or from
// workgroup memory is a per-lane scalar loop, while a uniform-buffer load is a plain gather. So this
// kernel uses no workgroup memory: one invocation is one column, it keeps ROWS = 32 output channels in
// registers, and everything indexed by the reduction channel k (weights, SPAdaIN tables, norm
// statistics) comes from uniform-buffer windows; only x (once per k) is a storage load. Measured on
// lavapipe with a 2-core EPYC, and why not further: docs/PERFORMANCE.md. Plans pick it on software
// adapters (MatmulKernel::Auto in crates/npt-gpu/src/kernels.rs; NPT_MATMUL=tiled|rows forces one).
//
// A dispatch covers ROWS output channels, a window of at most WINDOW reduction channels and the
// columns of one mesh in one chunk (so the norm statistics are one mesh's). Windows after the first
// add to y; the epilogue runs on the last. The plan (crates/npt-gpu/src/plan/ops.rs) records them.

// Mirrored field for field by RowsParams in crates/npt-gpu/src/params.rs.
struct RowsParams {
    out_ch: u32,
    in_ch: u32,
    cols: u32,       // columns of this chunk (x and y row stride)
    col_offset: u32, // global column of this chunk's first column
    verts: u32,      // vertices per mesh in this column space
    row0: u32,       // first output channel of this dispatch
    k0: u32,         // first reduction channel of this window
    kw: u32,         // reduction channels in this window
    seg0: u32,       // first column (in the chunk) of this dispatch's mesh segment
    seg_cols: u32,   // columns in the segment
    stats_rem: u32,  // index of (mesh, k0) in the statistics window
    flags: u32,      // 1: first window (adds the bias), 2: last window (epilogue)
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
    _pad3: u32,
}

@group(0) @binding(0) var<uniform> p: RowsParams;
@group(0) @binding(1) var<storage, read> wb: array<f32>;            // [out, in] weights, then [out] bias
@group(0) @binding(2) var<storage, read> x: array<f32>;             // [in, cols]
@group(0) @binding(3) var<storage, read_write> y: array<f32>;       // [out, cols]
@group(0) @binding(4) var<storage, read> ident: array<f32>;         // [verts, 3] identity xyz
@group(0) @binding(5) var<storage, read> residual: array<f32>;      // [out, cols]
// [k][ROWS] weights of this dispatch's rows and window, ROWS / 4 vec4 per k.
@group(0) @binding(6) var<uniform> w: array<vec4<f32>, 4096>;
// [k] (mean, 1/std) pairs of this mesh from channel k0 - stats_rem on, two per vec4.
@group(0) @binding(7) var<uniform> stats: array<vec4<f32>, 1024>;
// [k] gamma w.xyz, b; beta w.xyz, b of this window, two vec4 per k.
@group(0) @binding(8) var<uniform> modulation: array<vec4<f32>, 1024>;

override PROLOGUE: u32 = 0u;
override EPILOGUE: u32 = 0u;

const ROWS: u32 = 32u;
const GROUP: u32 = 64u;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    // Invocations past the segment compute its last column again and store nothing: an early return
    // would put the whole loop under an execution mask.
    let inside = gid.x < p.seg_cols;
    let n = p.seg0 + min(gid.x, p.seg_cols - 1u);
    let g = p.col_offset + n;
    let vert = g % p.verts;
    var q = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) {
        q = vec3<f32>(ident[vert * 3u], ident[vert * 3u + 1u], ident[vert * 3u + 2u]);
    }
    var a0 = vec4<f32>(0.0);
    var a1 = vec4<f32>(0.0);
    var a2 = vec4<f32>(0.0);
    var a3 = vec4<f32>(0.0);
    var a4 = vec4<f32>(0.0);
    var a5 = vec4<f32>(0.0);
    var a6 = vec4<f32>(0.0);
    var a7 = vec4<f32>(0.0);
    var xi = p.k0 * p.cols + n;
    for (var k = 0u; k < p.kw; k++) {
        var v = x[xi];
        xi += p.cols;
        if (PROLOGUE == 1u || PROLOGUE == 2u) {
            let e = p.stats_rem + k;
            let s4 = stats[e / 2u];
            let s = select(s4.xy, s4.zw, (e & 1u) == 1u);
            v = (v - s.x) * s.y;
        }
        if (PROLOGUE >= 2u) {
            let gm = modulation[2u * k];
            let bt = modulation[2u * k + 1u];
            v = v * (dot(gm.xyz, q) + gm.w) + dot(bt.xyz, q) + bt.w;
        }
        if (PROLOGUE != 0u) {
            v = max(v, 0.0);
        }
        let b = k * 8u;
        a0 += w[b] * v;
        a1 += w[b + 1u] * v;
        a2 += w[b + 2u] * v;
        a3 += w[b + 3u] * v;
        a4 += w[b + 4u] * v;
        a5 += w[b + 5u] * v;
        a6 += w[b + 6u] * v;
        a7 += w[b + 7u] * v;
    }
    if (!inside) {
        return;
    }
    let acc = array<vec4<f32>, 8>(a0, a1, a2, a3, a4, a5, a6, a7);
    let rows = min(ROWS, p.out_ch - p.row0);
    let bias_base = p.out_ch * p.in_ch;
    for (var r = 0u; r < rows; r++) {
        let o = p.row0 + r;
        let i = o * p.cols + n;
        var v = acc[r / 4u][r % 4u];
        if ((p.flags & 1u) != 0u) {
            v += wb[bias_base + o];
        } else {
            v += y[i];
        }
        if ((p.flags & 2u) != 0u) {
            if (EPILOGUE == 1u) {
                v += residual[i];
            }
            if (EPILOGUE == 2u) {
                // Clamped so exp-based tanh implementations cannot overflow to NaN; tanh(15) == 1 in f32.
                v = 2.0 * tanh(clamp(v, -15.0, 15.0));
            }
        }
        y[i] = v;
    }
}
