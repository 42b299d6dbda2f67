// 1x1 convolution as a tiled matrix product over one chunk of columns (vertices of one or more meshes):
//   y[o, n] = epilogue(bias[o] + sum_k w[o, k] * prologue(x[k, n]))
// The prologue fuses what precedes the convolution in the network, applied while a tile is loaded, so
// normalized or modulated activations are never written to memory:
//   0: x
//   1: relu(IN(x))                          encoder
//   2: relu(IN(x) * gamma(id) + beta(id))   SPAdaIN + ReLU
//   3: relu(x * gamma(id) + beta(id))       SPAdaIN without IN (first block of the max-pool variant)
// gamma and beta are 3->C convolutions of the identity vertex's xyz, computed here per element.
// The epilogue: 0 plain, 1 adds a residual (ResBlock sum), 2 applies 2*tanh (network output).

// Mirrored field for field by MatmulParams in crates/npt-gpu/src/params.rs.
struct MatmulParams {
    out_ch: u32,
    in_ch: u32,
    cols: u32,
    col_offset: u32, // global column of this chunk's first column
    verts: u32,      // vertices per mesh in this column space
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> p: MatmulParams;
@group(0) @binding(1) var<storage, read> wb: array<f32>;            // [out, in] weights, then [out] bias
@group(0) @binding(2) var<storage, read> x: array<f32>;             // [in, cols]
@group(0) @binding(3) var<storage, read_write> y: array<f32>;       // [out, cols]
@group(0) @binding(4) var<storage, read> stats: array<vec2<f32>>;   // [mesh, in]: mean, 1/std
@group(0) @binding(5) var<storage, read> modulation: array<f32>;    // [in, 8]: gamma w.xyz, b; beta w.xyz, b
@group(0) @binding(6) var<storage, read> ident: array<f32>;         // [verts, 3] identity xyz
@group(0) @binding(7) var<storage, read> residual: array<f32>;      // [out, cols]

override PROLOGUE: u32 = 0u;
override EPILOGUE: u32 = 0u;

const TM: u32 = 64u; // output channels per workgroup
const TN: u32 = 64u; // columns per workgroup
const TK: u32 = 16u; // reduction depth per tile

var<workgroup> ws: array<f32, 1024>; // [TK][TM]
var<workgroup> xs: array<f32, 1024>; // [TK][TN]

fn load_x(k: u32, n: u32) -> f32 {
    var v = x[k * p.cols + n];
    if (PROLOGUE == 0u) {
        return v;
    }
    let g = p.col_offset + n;
    let mesh = g / p.verts;
    if (PROLOGUE == 1u || PROLOGUE == 2u) {
        let s = stats[mesh * p.in_ch + k];
        v = (v - s.x) * s.y;
    }
    if (PROLOGUE >= 2u) {
        let vert = g - mesh * p.verts;
        let q = vec3<f32>(ident[vert * 3u], ident[vert * 3u + 1u], ident[vert * 3u + 2u]);
        let m = k * 8u;
        let gamma = modulation[m] * q.x + modulation[m + 1u] * q.y + modulation[m + 2u] * q.z + modulation[m + 3u];
        let beta = modulation[m + 4u] * q.x + modulation[m + 5u] * q.y + modulation[m + 6u] * q.z + modulation[m + 7u];
        v = v * gamma + beta;
    }
    return max(v, 0.0);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let tid = lid.y * 16u + lid.x;
    let row0 = wg.y * TM;
    let col0 = wg.x * TN;
    var acc: array<f32, 16>;
    for (var i = 0u; i < 16u; i++) {
        acc[i] = 0.0;
    }
    for (var k0 = 0u; k0 < p.in_ch; k0 += TK) {
        for (var i = 0u; i < 4u; i++) {
            let e = tid + i * 256u;
            // Weights: consecutive threads read consecutive k of one row.
            let wk = e % TK;
            let wo = e / TK;
            var wv = 0.0;
            if (row0 + wo < p.out_ch && k0 + wk < p.in_ch) {
                wv = wb[(row0 + wo) * p.in_ch + k0 + wk];
            }
            ws[wk * TM + wo] = wv;
            // Activations: consecutive threads read consecutive columns of one channel.
            let xn = e % TN;
            let xk = e / TN;
            var xv = 0.0;
            if (col0 + xn < p.cols && k0 + xk < p.in_ch) {
                xv = load_x(k0 + xk, col0 + xn);
            }
            xs[xk * TN + xn] = xv;
        }
        workgroupBarrier();
        for (var kk = 0u; kk < TK; kk++) {
            var a: array<f32, 4>;
            var b: array<f32, 4>;
            for (var i = 0u; i < 4u; i++) {
                a[i] = ws[kk * TM + lid.y + 16u * i];
                b[i] = xs[kk * TN + lid.x + 16u * i];
            }
            for (var i = 0u; i < 4u; i++) {
                for (var j = 0u; j < 4u; j++) {
                    acc[i * 4u + j] += a[i] * b[j];
                }
            }
        }
        workgroupBarrier();
    }
    let bias_base = p.out_ch * p.in_ch;
    for (var i = 0u; i < 4u; i++) {
        let o = row0 + lid.y + 16u * i;
        if (o >= p.out_ch) {
            continue;
        }
        for (var j = 0u; j < 4u; j++) {
            let n = col0 + lid.x + 16u * j;
            if (n >= p.cols) {
                continue;
            }
            var v = acc[i * 4u + j] + wb[bias_base + o];
            if (EPILOGUE == 1u) {
                v += residual[o * p.cols + n];
            }
            if (EPILOGUE == 2u) {
                // Clamped so exp-based tanh implementations cannot overflow to NaN; tanh(15) == 1 in f32.
                v = 2.0 * tanh(clamp(v, -15.0, 15.0));
            }
            y[o * p.cols + n] = v;
        }
    }
}
