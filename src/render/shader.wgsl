// The factory renderer: one textured, lit pass writing gray (what the camera sees), metric depth
// along the optical axis, and the instance id of every pixel.

struct Uniforms {
    clip_from_world: mat4x4<f32>,
    camera_from_world: mat4x4<f32>,
    // xyz: position of a ceiling lamp (world, metres); w: its intensity. Unused lamps have w = 0.
    lamps: array<vec4<f32>, 8>,
    // xyz: direction towards the sun-like key light; w: its intensity.
    key: vec4<f32>,
    // x: ambient light.
    ambient: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var albedo_tex: texture_2d_array<f32>;
@group(0) @binding(2) var albedo_sampler: sampler;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) layer: u32,
    @location(4) id: u32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) @interpolate(flat) layer: u32,
    @location(4) @interpolate(flat) id: u32,
    @location(5) view_z: f32,
    // The light falling on the surface, evaluated per vertex: the ambient, the key light (the
    // normal is the face's own, so it is the same at each of its vertices) and the ceiling lamps
    // (the mesh is subdivided into cells of about a metre, and lamp light varies slowly at that
    // scale). Per-pixel lamps cost lavapipe 14 ms a stereo pair; the per-pixel key light, 10 %
    // of the simulator's CPU time (bench_hall --perception off).
    @location(6) light: f32,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var o: VertexOut;
    let p = vec4<f32>(v.position, 1.0);
    o.clip = u.clip_from_world * p;
    o.world = v.position;
    o.normal = v.normal;
    o.uv = v.uv;
    o.layer = v.layer;
    o.id = v.id;
    o.view_z = (u.camera_from_world * p).z;
    var light = 0.0;
    for (var k = 0u; k < 8u; k = k + 1u) {
        let lamp = u.lamps[k];
        let d = lamp.xyz - v.position;
        let r2 = max(dot(d, d), 0.25);
        light = light + lamp.w * max(dot(v.normal, d * inverseSqrt(r2)), 0.0) / r2;
    }
    // The key light too: the normal is the face's own, the same at its every vertex.
    let key = u.key.w * max(dot(v.normal, normalize(u.key.xyz)), 0.0);
    o.light = u.ambient.x + key + light;
    return o;
}

struct FragmentOut {
    @location(0) gray: vec4<f32>,
    @location(1) depth: f32,
    @location(2) id: u32,
};

// What the camera sees: the material's albedo under the light.
fn shade(i: VertexOut) -> vec4<f32> {
    let light = i.light;
    let albedo = textureSample(albedo_tex, albedo_sampler, i.uv, i.layer).r;
    return vec4<f32>(clamp(albedo * light, 0.0, 1.0), 0.0, 0.0, 1.0);
}

// The image with its truth: depth along the optical axis and the instance id.
@fragment
fn fs_main(i: VertexOut) -> FragmentOut {
    var o: FragmentOut;
    o.gray = shade(i);
    o.depth = i.view_z;
    o.id = i.id;
    return o;
}

struct GrayOut {
    @location(0) gray: vec4<f32>,
};

// The image alone, for the frames nobody records or judges.
@fragment
fn fs_gray(i: VertexOut) -> GrayOut {
    var o: GrayOut;
    o.gray = shade(i);
    return o;
}
