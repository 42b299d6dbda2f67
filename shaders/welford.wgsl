// Chan's parallel merge of (count, mean, M2) triples; prepended to stats.wgsl and finalize.wgsl.

fn merge(a: vec3<f32>, b: vec3<f32>) -> vec3<f32> {
    let n = a.x + b.x;
    if (n == 0.0) {
        return vec3<f32>(0.0);
    }
    let d = b.y - a.y;
    return vec3<f32>(n, a.y + d * b.x / n, a.z + b.z + d * d * a.x * b.x / n);
}
