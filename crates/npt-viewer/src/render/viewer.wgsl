// The viewer's 3D pass (meshes, wireframe, ground grid) into an offscreen sRGB target, and the blit
// that copies that target into egui's render pass inside a paint callback.

struct Camera {
    view_proj: mat4x4<f32>,
    // xyz: eye position (world).
    eye: vec4<f32>,
    // xyz: direction towards the key light (world); w: 1 = use vertex colours, 0 = base colour.
    light: vec4<f32>,
    // rgb: base colour (linear) when vertex colours are off.
    base: vec4<f32>,
    // x: how far wireframe lines are pulled towards the eye (fraction of the distance).
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> cam: Camera;

struct MeshIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
};

struct MeshOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
};

@vertex
fn vs_mesh(v: MeshIn) -> MeshOut {
    var o: MeshOut;
    o.clip = cam.view_proj * vec4<f32>(v.position, 1.0);
    o.world = v.position;
    o.normal = v.normal;
    o.color = mix(cam.base.rgb, v.color, cam.light.w);
    return o;
}

@fragment
fn fs_mesh(i: MeshOut) -> @location(0) vec4<f32> {
    let view = normalize(cam.eye.xyz - i.world);
    var n = normalize(i.normal);
    // Two-sided: scanned and generated meshes do not always wind their faces consistently.
    if dot(n, view) < 0.0 {
        n = -n;
    }
    let key = normalize(cam.light.xyz);
    // A dim fill from near the eye keeps the side away from the key light readable.
    let fill = normalize(2.0 * view - key);
    let diffuse = 0.78 * max(dot(n, key), 0.0) + 0.22 * max(dot(n, fill), 0.0);
    let h = normalize(key + view);
    let spec = 0.12 * pow(max(dot(n, h), 0.0), 32.0);
    let rim = 0.10 * pow(1.0 - max(dot(n, view), 0.0), 3.0);
    let rgb = i.color * (0.18 + diffuse) + vec3<f32>(spec + rim);
    return vec4<f32>(rgb, 1.0);
}

struct LineIn {
    @location(0) position: vec3<f32>,
    // Linear colour and opacity.
    @location(1) color: vec4<f32>,
    // 1 pulls the line towards the eye (a wireframe over its own surface), 0 leaves it.
    @location(2) lift: f32,
};

struct LineOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_line(v: LineIn) -> LineOut {
    var o: LineOut;
    let lifted = mix(v.position, cam.eye.xyz, cam.params.x * v.lift);
    o.clip = cam.view_proj * vec4<f32>(lifted, 1.0);
    o.color = v.color;
    return o;
}

@fragment
fn fs_line(i: LineOut) -> @location(0) vec4<f32> {
    return i.color;
}

// ---- blit: offscreen target -> egui's pass (one triangle that covers the callback's viewport) ----

// Bindings 1 and 2 so that no pair (group, binding) is declared twice in this module.
@group(0) @binding(1) var scene: texture_2d<f32>;
@group(0) @binding(2) var scene_sampler: sampler;

struct BlitOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_blit(@builtin(vertex_index) k: u32) -> BlitOut {
    let xy = vec2<f32>(f32((k << 1u) & 2u), f32(k & 2u));
    var o: BlitOut;
    o.clip = vec4<f32>(xy * 2.0 - 1.0, 0.0, 1.0);
    o.uv = vec2<f32>(xy.x, 1.0 - xy.y);
    return o;
}

// egui's target is sRGB-encoding: hand it linear values.
@fragment
fn fs_blit_linear(i: BlitOut) -> @location(0) vec4<f32> {
    return vec4<f32>(textureSample(scene, scene_sampler, i.uv).rgb, 1.0);
}

// egui's target stores gamma-space values as they are (the usual case): encode here.
@fragment
fn fs_blit_encode(i: BlitOut) -> @location(0) vec4<f32> {
    let c = textureSample(scene, scene_sampler, i.uv).rgb;
    let lo = c * 12.92;
    let hi = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return vec4<f32>(select(hi, lo, c <= vec3<f32>(0.0031308)), 1.0);
}
