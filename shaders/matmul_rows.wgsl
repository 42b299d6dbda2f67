// 1x1 convolution for software Vulkan (llvmpipe), the same operation as matmul.wgsl:
//   y[o, n] = epilogue(bias[o] + sum_k w[o, k] * prologue(x[k, n]))
// llvmpipe runs 8 invocations per SIMD vector; in Mesa 22.3 a load from a storage buffer or from
// workgroup memory is a per-lane scalar loop, while a uniform-buffer load is a plain gather. So this
// kernel uses no workgroup memory, takes everything indexed by the reduction channel k (weights,
// SPAdaIN tables, norm statistics) from uniform-buffer windows, and makes each load feed as many
// multiply-adds as it can: one invocation keeps ROWS = 32 output channels of COLS = 16 columns in
// registers, so per k it loads 16 activations (storage) and 32 weights (uniform) for 512
// multiply-adds. Measured on lavapipe with a 2-core EPYC (docs/PERFORMANCE.md): 16 columns are
// 1.5-2.2x one column on Mesa 22.3 and 3.1x on Mesa 25.0; 32 columns or 64 channels are slower. Plans
// pick it on software adapters (MatmulKernel::Auto in crates/npt-gpu/src/kernels.rs;
// NPT_MATMUL=tiled|rows forces one).
//
// A dispatch covers ROWS output channels, a window of at most WINDOW reduction channels and the
// columns of one mesh in one chunk (so the norm statistics are one mesh's). Windows after the first
// add to y; the epilogue runs on the last. The plan (crates/npt-gpu/src/plan/ops.rs) records them.
// The entry point is spelled out (xtask/src/shaders.rs writes it): as loops over an array it ran
// 3.8x slower.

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

// crates/npt-gpu/src/upload.rs mirrors ROWS, COLS and the workgroup size (GROUP).
const ROWS: u32 = 32u;
const COLS: u32 = 16u;

// Invocations past the segment compute its last column again and store nothing: an early return
// would put the whole loop under an execution mask.
fn column(c: u32) -> u32 {
    return p.seg0 + min(c, p.seg_cols - 1u);
}

// The identity vertex under column n (SPAdaIN prologues modulate by it).
fn identity_xyz(n: u32) -> vec3<f32> {
    let vert = (p.col_offset + n) % p.verts;
    return vec3<f32>(ident[vert * 3u], ident[vert * 3u + 1u], ident[vert * 3u + 2u]);
}

// Called once per column, so the stats and modulation loads repeat per column; loading them once per
// channel into a struct was not faster on Mesa 22.3 (docs/PERFORMANCE.md).
fn prologue(x_kn: f32, k: u32, q: vec3<f32>) -> f32 {
    var v = x_kn;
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
    return v;
}

// Column n of the chunk gets its ROWS sums (when inside the segment): bias or the earlier windows'
// partial sums added, the epilogue on the last window.
fn store(inside: bool, n: u32, acc: array<vec4<f32>, 8>) {
    if (!inside) {
        return;
    }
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

// ---- generated by `cargo xtask shaders` (xtask/src/shaders.rs): do not edit below ----
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c0 = gid.x * COLS;
    let n0 = column(c0 + 0u);
    var q0 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q0 = identity_xyz(n0); }
    var a0_0 = vec4<f32>(0.0);
    var a0_1 = vec4<f32>(0.0);
    var a0_2 = vec4<f32>(0.0);
    var a0_3 = vec4<f32>(0.0);
    var a0_4 = vec4<f32>(0.0);
    var a0_5 = vec4<f32>(0.0);
    var a0_6 = vec4<f32>(0.0);
    var a0_7 = vec4<f32>(0.0);
    let n1 = column(c0 + 1u);
    var q1 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q1 = identity_xyz(n1); }
    var a1_0 = vec4<f32>(0.0);
    var a1_1 = vec4<f32>(0.0);
    var a1_2 = vec4<f32>(0.0);
    var a1_3 = vec4<f32>(0.0);
    var a1_4 = vec4<f32>(0.0);
    var a1_5 = vec4<f32>(0.0);
    var a1_6 = vec4<f32>(0.0);
    var a1_7 = vec4<f32>(0.0);
    let n2 = column(c0 + 2u);
    var q2 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q2 = identity_xyz(n2); }
    var a2_0 = vec4<f32>(0.0);
    var a2_1 = vec4<f32>(0.0);
    var a2_2 = vec4<f32>(0.0);
    var a2_3 = vec4<f32>(0.0);
    var a2_4 = vec4<f32>(0.0);
    var a2_5 = vec4<f32>(0.0);
    var a2_6 = vec4<f32>(0.0);
    var a2_7 = vec4<f32>(0.0);
    let n3 = column(c0 + 3u);
    var q3 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q3 = identity_xyz(n3); }
    var a3_0 = vec4<f32>(0.0);
    var a3_1 = vec4<f32>(0.0);
    var a3_2 = vec4<f32>(0.0);
    var a3_3 = vec4<f32>(0.0);
    var a3_4 = vec4<f32>(0.0);
    var a3_5 = vec4<f32>(0.0);
    var a3_6 = vec4<f32>(0.0);
    var a3_7 = vec4<f32>(0.0);
    let n4 = column(c0 + 4u);
    var q4 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q4 = identity_xyz(n4); }
    var a4_0 = vec4<f32>(0.0);
    var a4_1 = vec4<f32>(0.0);
    var a4_2 = vec4<f32>(0.0);
    var a4_3 = vec4<f32>(0.0);
    var a4_4 = vec4<f32>(0.0);
    var a4_5 = vec4<f32>(0.0);
    var a4_6 = vec4<f32>(0.0);
    var a4_7 = vec4<f32>(0.0);
    let n5 = column(c0 + 5u);
    var q5 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q5 = identity_xyz(n5); }
    var a5_0 = vec4<f32>(0.0);
    var a5_1 = vec4<f32>(0.0);
    var a5_2 = vec4<f32>(0.0);
    var a5_3 = vec4<f32>(0.0);
    var a5_4 = vec4<f32>(0.0);
    var a5_5 = vec4<f32>(0.0);
    var a5_6 = vec4<f32>(0.0);
    var a5_7 = vec4<f32>(0.0);
    let n6 = column(c0 + 6u);
    var q6 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q6 = identity_xyz(n6); }
    var a6_0 = vec4<f32>(0.0);
    var a6_1 = vec4<f32>(0.0);
    var a6_2 = vec4<f32>(0.0);
    var a6_3 = vec4<f32>(0.0);
    var a6_4 = vec4<f32>(0.0);
    var a6_5 = vec4<f32>(0.0);
    var a6_6 = vec4<f32>(0.0);
    var a6_7 = vec4<f32>(0.0);
    let n7 = column(c0 + 7u);
    var q7 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q7 = identity_xyz(n7); }
    var a7_0 = vec4<f32>(0.0);
    var a7_1 = vec4<f32>(0.0);
    var a7_2 = vec4<f32>(0.0);
    var a7_3 = vec4<f32>(0.0);
    var a7_4 = vec4<f32>(0.0);
    var a7_5 = vec4<f32>(0.0);
    var a7_6 = vec4<f32>(0.0);
    var a7_7 = vec4<f32>(0.0);
    let n8 = column(c0 + 8u);
    var q8 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q8 = identity_xyz(n8); }
    var a8_0 = vec4<f32>(0.0);
    var a8_1 = vec4<f32>(0.0);
    var a8_2 = vec4<f32>(0.0);
    var a8_3 = vec4<f32>(0.0);
    var a8_4 = vec4<f32>(0.0);
    var a8_5 = vec4<f32>(0.0);
    var a8_6 = vec4<f32>(0.0);
    var a8_7 = vec4<f32>(0.0);
    let n9 = column(c0 + 9u);
    var q9 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q9 = identity_xyz(n9); }
    var a9_0 = vec4<f32>(0.0);
    var a9_1 = vec4<f32>(0.0);
    var a9_2 = vec4<f32>(0.0);
    var a9_3 = vec4<f32>(0.0);
    var a9_4 = vec4<f32>(0.0);
    var a9_5 = vec4<f32>(0.0);
    var a9_6 = vec4<f32>(0.0);
    var a9_7 = vec4<f32>(0.0);
    let n10 = column(c0 + 10u);
    var q10 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q10 = identity_xyz(n10); }
    var a10_0 = vec4<f32>(0.0);
    var a10_1 = vec4<f32>(0.0);
    var a10_2 = vec4<f32>(0.0);
    var a10_3 = vec4<f32>(0.0);
    var a10_4 = vec4<f32>(0.0);
    var a10_5 = vec4<f32>(0.0);
    var a10_6 = vec4<f32>(0.0);
    var a10_7 = vec4<f32>(0.0);
    let n11 = column(c0 + 11u);
    var q11 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q11 = identity_xyz(n11); }
    var a11_0 = vec4<f32>(0.0);
    var a11_1 = vec4<f32>(0.0);
    var a11_2 = vec4<f32>(0.0);
    var a11_3 = vec4<f32>(0.0);
    var a11_4 = vec4<f32>(0.0);
    var a11_5 = vec4<f32>(0.0);
    var a11_6 = vec4<f32>(0.0);
    var a11_7 = vec4<f32>(0.0);
    let n12 = column(c0 + 12u);
    var q12 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q12 = identity_xyz(n12); }
    var a12_0 = vec4<f32>(0.0);
    var a12_1 = vec4<f32>(0.0);
    var a12_2 = vec4<f32>(0.0);
    var a12_3 = vec4<f32>(0.0);
    var a12_4 = vec4<f32>(0.0);
    var a12_5 = vec4<f32>(0.0);
    var a12_6 = vec4<f32>(0.0);
    var a12_7 = vec4<f32>(0.0);
    let n13 = column(c0 + 13u);
    var q13 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q13 = identity_xyz(n13); }
    var a13_0 = vec4<f32>(0.0);
    var a13_1 = vec4<f32>(0.0);
    var a13_2 = vec4<f32>(0.0);
    var a13_3 = vec4<f32>(0.0);
    var a13_4 = vec4<f32>(0.0);
    var a13_5 = vec4<f32>(0.0);
    var a13_6 = vec4<f32>(0.0);
    var a13_7 = vec4<f32>(0.0);
    let n14 = column(c0 + 14u);
    var q14 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q14 = identity_xyz(n14); }
    var a14_0 = vec4<f32>(0.0);
    var a14_1 = vec4<f32>(0.0);
    var a14_2 = vec4<f32>(0.0);
    var a14_3 = vec4<f32>(0.0);
    var a14_4 = vec4<f32>(0.0);
    var a14_5 = vec4<f32>(0.0);
    var a14_6 = vec4<f32>(0.0);
    var a14_7 = vec4<f32>(0.0);
    let n15 = column(c0 + 15u);
    var q15 = vec3<f32>(0.0);
    if (PROLOGUE >= 2u) { q15 = identity_xyz(n15); }
    var a15_0 = vec4<f32>(0.0);
    var a15_1 = vec4<f32>(0.0);
    var a15_2 = vec4<f32>(0.0);
    var a15_3 = vec4<f32>(0.0);
    var a15_4 = vec4<f32>(0.0);
    var a15_5 = vec4<f32>(0.0);
    var a15_6 = vec4<f32>(0.0);
    var a15_7 = vec4<f32>(0.0);
    var xi = p.k0 * p.cols;
    for (var k = 0u; k < p.kw; k++) {
        let v0 = prologue(x[xi + n0], k, q0);
        let v1 = prologue(x[xi + n1], k, q1);
        let v2 = prologue(x[xi + n2], k, q2);
        let v3 = prologue(x[xi + n3], k, q3);
        let v4 = prologue(x[xi + n4], k, q4);
        let v5 = prologue(x[xi + n5], k, q5);
        let v6 = prologue(x[xi + n6], k, q6);
        let v7 = prologue(x[xi + n7], k, q7);
        let v8 = prologue(x[xi + n8], k, q8);
        let v9 = prologue(x[xi + n9], k, q9);
        let v10 = prologue(x[xi + n10], k, q10);
        let v11 = prologue(x[xi + n11], k, q11);
        let v12 = prologue(x[xi + n12], k, q12);
        let v13 = prologue(x[xi + n13], k, q13);
        let v14 = prologue(x[xi + n14], k, q14);
        let v15 = prologue(x[xi + n15], k, q15);
        xi += p.cols;
        let b = k * 8u;
        let w0 = w[b + 0u];
        a0_0 += w0 * v0;
        a1_0 += w0 * v1;
        a2_0 += w0 * v2;
        a3_0 += w0 * v3;
        a4_0 += w0 * v4;
        a5_0 += w0 * v5;
        a6_0 += w0 * v6;
        a7_0 += w0 * v7;
        a8_0 += w0 * v8;
        a9_0 += w0 * v9;
        a10_0 += w0 * v10;
        a11_0 += w0 * v11;
        a12_0 += w0 * v12;
        a13_0 += w0 * v13;
        a14_0 += w0 * v14;
        a15_0 += w0 * v15;
        let w1 = w[b + 1u];
        a0_1 += w1 * v0;
        a1_1 += w1 * v1;
        a2_1 += w1 * v2;
        a3_1 += w1 * v3;
        a4_1 += w1 * v4;
        a5_1 += w1 * v5;
        a6_1 += w1 * v6;
        a7_1 += w1 * v7;
        a8_1 += w1 * v8;
        a9_1 += w1 * v9;
        a10_1 += w1 * v10;
        a11_1 += w1 * v11;
        a12_1 += w1 * v12;
        a13_1 += w1 * v13;
        a14_1 += w1 * v14;
        a15_1 += w1 * v15;
        let w2 = w[b + 2u];
        a0_2 += w2 * v0;
        a1_2 += w2 * v1;
        a2_2 += w2 * v2;
        a3_2 += w2 * v3;
        a4_2 += w2 * v4;
        a5_2 += w2 * v5;
        a6_2 += w2 * v6;
        a7_2 += w2 * v7;
        a8_2 += w2 * v8;
        a9_2 += w2 * v9;
        a10_2 += w2 * v10;
        a11_2 += w2 * v11;
        a12_2 += w2 * v12;
        a13_2 += w2 * v13;
        a14_2 += w2 * v14;
        a15_2 += w2 * v15;
        let w3 = w[b + 3u];
        a0_3 += w3 * v0;
        a1_3 += w3 * v1;
        a2_3 += w3 * v2;
        a3_3 += w3 * v3;
        a4_3 += w3 * v4;
        a5_3 += w3 * v5;
        a6_3 += w3 * v6;
        a7_3 += w3 * v7;
        a8_3 += w3 * v8;
        a9_3 += w3 * v9;
        a10_3 += w3 * v10;
        a11_3 += w3 * v11;
        a12_3 += w3 * v12;
        a13_3 += w3 * v13;
        a14_3 += w3 * v14;
        a15_3 += w3 * v15;
        let w4 = w[b + 4u];
        a0_4 += w4 * v0;
        a1_4 += w4 * v1;
        a2_4 += w4 * v2;
        a3_4 += w4 * v3;
        a4_4 += w4 * v4;
        a5_4 += w4 * v5;
        a6_4 += w4 * v6;
        a7_4 += w4 * v7;
        a8_4 += w4 * v8;
        a9_4 += w4 * v9;
        a10_4 += w4 * v10;
        a11_4 += w4 * v11;
        a12_4 += w4 * v12;
        a13_4 += w4 * v13;
        a14_4 += w4 * v14;
        a15_4 += w4 * v15;
        let w5 = w[b + 5u];
        a0_5 += w5 * v0;
        a1_5 += w5 * v1;
        a2_5 += w5 * v2;
        a3_5 += w5 * v3;
        a4_5 += w5 * v4;
        a5_5 += w5 * v5;
        a6_5 += w5 * v6;
        a7_5 += w5 * v7;
        a8_5 += w5 * v8;
        a9_5 += w5 * v9;
        a10_5 += w5 * v10;
        a11_5 += w5 * v11;
        a12_5 += w5 * v12;
        a13_5 += w5 * v13;
        a14_5 += w5 * v14;
        a15_5 += w5 * v15;
        let w6 = w[b + 6u];
        a0_6 += w6 * v0;
        a1_6 += w6 * v1;
        a2_6 += w6 * v2;
        a3_6 += w6 * v3;
        a4_6 += w6 * v4;
        a5_6 += w6 * v5;
        a6_6 += w6 * v6;
        a7_6 += w6 * v7;
        a8_6 += w6 * v8;
        a9_6 += w6 * v9;
        a10_6 += w6 * v10;
        a11_6 += w6 * v11;
        a12_6 += w6 * v12;
        a13_6 += w6 * v13;
        a14_6 += w6 * v14;
        a15_6 += w6 * v15;
        let w7 = w[b + 7u];
        a0_7 += w7 * v0;
        a1_7 += w7 * v1;
        a2_7 += w7 * v2;
        a3_7 += w7 * v3;
        a4_7 += w7 * v4;
        a5_7 += w7 * v5;
        a6_7 += w7 * v6;
        a7_7 += w7 * v7;
        a8_7 += w7 * v8;
        a9_7 += w7 * v9;
        a10_7 += w7 * v10;
        a11_7 += w7 * v11;
        a12_7 += w7 * v12;
        a13_7 += w7 * v13;
        a14_7 += w7 * v14;
        a15_7 += w7 * v15;
    }
    store(c0 + 0u < p.seg_cols, n0, array<vec4<f32>, 8>(a0_0, a0_1, a0_2, a0_3, a0_4, a0_5, a0_6, a0_7));
    store(c0 + 1u < p.seg_cols, n1, array<vec4<f32>, 8>(a1_0, a1_1, a1_2, a1_3, a1_4, a1_5, a1_6, a1_7));
    store(c0 + 2u < p.seg_cols, n2, array<vec4<f32>, 8>(a2_0, a2_1, a2_2, a2_3, a2_4, a2_5, a2_6, a2_7));
    store(c0 + 3u < p.seg_cols, n3, array<vec4<f32>, 8>(a3_0, a3_1, a3_2, a3_3, a3_4, a3_5, a3_6, a3_7));
    store(c0 + 4u < p.seg_cols, n4, array<vec4<f32>, 8>(a4_0, a4_1, a4_2, a4_3, a4_4, a4_5, a4_6, a4_7));
    store(c0 + 5u < p.seg_cols, n5, array<vec4<f32>, 8>(a5_0, a5_1, a5_2, a5_3, a5_4, a5_5, a5_6, a5_7));
    store(c0 + 6u < p.seg_cols, n6, array<vec4<f32>, 8>(a6_0, a6_1, a6_2, a6_3, a6_4, a6_5, a6_6, a6_7));
    store(c0 + 7u < p.seg_cols, n7, array<vec4<f32>, 8>(a7_0, a7_1, a7_2, a7_3, a7_4, a7_5, a7_6, a7_7));
    store(c0 + 8u < p.seg_cols, n8, array<vec4<f32>, 8>(a8_0, a8_1, a8_2, a8_3, a8_4, a8_5, a8_6, a8_7));
    store(c0 + 9u < p.seg_cols, n9, array<vec4<f32>, 8>(a9_0, a9_1, a9_2, a9_3, a9_4, a9_5, a9_6, a9_7));
    store(c0 + 10u < p.seg_cols, n10, array<vec4<f32>, 8>(a10_0, a10_1, a10_2, a10_3, a10_4, a10_5, a10_6, a10_7));
    store(c0 + 11u < p.seg_cols, n11, array<vec4<f32>, 8>(a11_0, a11_1, a11_2, a11_3, a11_4, a11_5, a11_6, a11_7));
    store(c0 + 12u < p.seg_cols, n12, array<vec4<f32>, 8>(a12_0, a12_1, a12_2, a12_3, a12_4, a12_5, a12_6, a12_7));
    store(c0 + 13u < p.seg_cols, n13, array<vec4<f32>, 8>(a13_0, a13_1, a13_2, a13_3, a13_4, a13_5, a13_6, a13_7));
    store(c0 + 14u < p.seg_cols, n14, array<vec4<f32>, 8>(a14_0, a14_1, a14_2, a14_3, a14_4, a14_5, a14_6, a14_7));
    store(c0 + 15u < p.seg_cols, n15, array<vec4<f32>, 8>(a15_0, a15_1, a15_2, a15_3, a15_4, a15_5, a15_6, a15_7));
}
// ---- end of generated code ----
