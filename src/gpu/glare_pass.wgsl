// The per-source glare pass: one instanced draw of camera-facing quads,
// each textured from a layer of the glare atlas (a peak-normalised
// Rgba16Float PSF with its mip chain) and added into the HDR target
// (blend One + One) before bloom and tonemapping.
//
// A quad's light at a texel t is min(luminance · scale, max_value /
// max(1, max colour)) · colour · t, where scale (the PSF's transmitted
// fraction × its peak's share) is the slot's, read here from the atlas so
// that whoever fills the slot sets its brightness.

// Shaders may assume floats are finite (WGSL §15.7), so `x != x` can be
// folded away: non-finite values are found by their exponent bits.
fn glare_finite_or_zero(v: vec3<f32>, max_value: f32) -> vec3<f32> {
    let bits = bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u);
    let ok = bits != vec3<u32>(0x7f800000u);
    return select(vec3<f32>(0.0), clamp(v, vec3<f32>(0.0), vec3<f32>(max_value)), ok);
}

@group(0) @binding(0) var<uniform> view: GlareView;
@group(0) @binding(1) var<storage, read> instances: array<GlareInstance>;
@group(0) @binding(2) var<storage, read> scales: array<f32>;
@group(0) @binding(3) var atlas: texture_2d_array<f32>;
@group(0) @binding(4) var atlas_sampler: sampler;

struct QuadOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) @interpolate(flat) layer: u32,
    @location(2) @interpolate(flat) rgb: vec3<f32>,
}

@vertex
fn glare_quad(@builtin(vertex_index) v: u32, @builtin(instance_index) i: u32) -> QuadOut {
    let g = instances[i];
    // Two triangles: corners 0..5 over (0,0) (1,0) (0,1) (0,1) (1,0) (1,1)
    // in uv, texture row 0 at the top (as Bevy's Rectangle mesh maps it).
    let corner = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(0.0, 1.0),
        vec2<f32>(0.0, 1.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
    );
    let uv = corner[v % 6u];
    // From the quad's centre: +u along the axis, +v down (−y rotated).
    let local = vec2<f32>(uv.x - 0.5, 0.5 - uv.y) * (2.0 * g.half_side);
    let u_axis = g.axis;
    let v_axis = vec2<f32>(-g.axis.y, g.axis.x);
    let offset = local.x * u_axis + local.y * v_axis;
    let position = view.clip_from_view * vec4<f32>(g.centre + vec3<f32>(offset, 0.0), 1.0);
    let limit = view.max_value / max(1.0, max(g.color.x, max(g.color.y, g.color.z)));
    // Non-finite light draws nothing (min(NaN, limit) may be the limit).
    let light = g.luminance * scales[g.layer];
    let finite = (bitcast<u32>(light) & 0x7f800000u) != 0x7f800000u;
    let peak = select(0.0, min(light, limit), finite && light > 0.0);
    return QuadOut(position, uv, g.layer, g.color * peak);
}

@fragment
fn glare_texels(in: QuadOut) -> @location(0) vec4<f32> {
    let t = textureSample(atlas, atlas_sampler, in.uv, in.layer).rgb;
    return vec4<f32>(glare_finite_or_zero(in.rgb * t, view.max_value), 0.0);
}
