// The per-source glare pass: one instanced draw of quads, each textured
// from a layer of the glare atlas (a peak-normalised Rgba16Float PSF with
// its mip chain) and added into the HDR target (blend One + One) before
// bloom and tonemapping.
//
// A PSF's samples are a grid in the direction cosines (α, β) about its
// source's direction s (the far field's own coordinates: a spatial
// frequency times the wavelength). Its quad lies in the plane facing s at
// `quad_distance_m` and covers the grid; each fragment finds its view
// direction d, reads the PSF at (α, β) = (d·e_u, d·e_v), and draws
// luminance γ·L·t with γ = d·s: a sample's energy spreads over the solid
// angle dα·dβ/γ, so the light drawn is the PSF's at any angle from the
// source, not only near it.
//
// Its light at a texel t is min(luminance · scale, max_value /
// max(1, max colour)) · colour · t · γ, where scale (the PSF's transmitted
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
    // The fragment's point on the quad, view space: its direction is the
    // fragment's.
    @location(0) view_position: vec3<f32>,
    @location(1) @interpolate(flat) layer: u32,
    @location(2) @interpolate(flat) rgb: vec3<f32>,
    @location(3) @interpolate(flat) s: vec3<f32>,
    @location(4) @interpolate(flat) e_u: vec3<f32>,
    @location(5) @interpolate(flat) e_v: vec3<f32>,
    // 1/(2·half_extent), and the half texel 0.5/N that puts the PSF's axis
    // sample (column and row N/2) on s.
    @location(6) @interpolate(flat) scale_offset: vec2<f32>,
}

// The direction (α, β, γ) about (e_u, e_v, s) of plane point (a, b): the
// point s + a·e_u + b·e_v normalised. Its inverse is (α/γ, β/γ).
fn glare_plane_point(alpha: f32, beta: f32) -> vec2<f32> {
    // Directions at most 84° from s: the quad stays finite (tan 84° ≈ 9.5).
    let r2 = alpha * alpha + beta * beta;
    let k = select(1.0, sqrt(0.989 / r2), r2 > 0.989);
    let a = alpha * k;
    let b = beta * k;
    let gamma = sqrt(max(1.0 - a * a - b * b, 1e-4));
    return vec2<f32>(a, b) / gamma;
}

@vertex
fn glare_quad(@builtin(vertex_index) v: u32, @builtin(instance_index) i: u32) -> QuadOut {
    let g = instances[i];
    let s = normalize(g.direction);
    // e_x: the view's +x off s (the view's +y for a source straight up or
    // down the view's x axis); e_y = e_x × s.
    var x = vec3<f32>(1.0, 0.0, 0.0) - s.x * s;
    if dot(x, x) < 1e-6 {
        x = vec3<f32>(0.0, 1.0, 0.0) - s.y * s;
    }
    let e_x = normalize(x);
    let e_y = cross(e_x, s);
    let e_u = g.axis.x * e_x + g.axis.y * e_y;
    let e_v = -g.axis.y * e_x + g.axis.x * e_y;
    // The texture spans α from −A − h to A − h and β from −A + h to A + h
    // (A the half extent, h half a sample): its corners bound the quad,
    // the plane coordinates growing with |α| and |β| alike.
    let n = f32(max(g.side, 1u));
    let h = g.half_extent / n;
    let lo = vec2<f32>(-g.half_extent - h, -g.half_extent + h);
    let hi = vec2<f32>(g.half_extent - h, g.half_extent + h);
    let c0 = glare_plane_point(lo.x, lo.y);
    let c1 = glare_plane_point(hi.x, lo.y);
    let c2 = glare_plane_point(lo.x, hi.y);
    let c3 = glare_plane_point(hi.x, hi.y);
    let p_lo = min(min(c0, c1), min(c2, c3));
    let p_hi = max(max(c0, c1), max(c2, c3));
    // Two triangles over the bounding rectangle.
    let corner = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(0.0, 1.0),
        vec2<f32>(0.0, 1.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
    );
    let ab = mix(p_lo, p_hi, corner[v % 6u]);
    let p = view.quad_distance_m * (s + ab.x * e_u + ab.y * e_v);
    let limit = view.max_value / max(1.0, max(g.color.x, max(g.color.y, g.color.z)));
    // Non-finite light draws nothing (min(NaN, limit) may be the limit).
    let light = g.luminance * scales[g.layer];
    let finite = (bitcast<u32>(light) & 0x7f800000u) != 0x7f800000u;
    let peak = select(0.0, min(light, limit), finite && light > 0.0);
    let scale_offset = vec2<f32>(0.5 / max(g.half_extent, 1e-30), 0.5 / n);
    // The pass has no depth: every point in front of the eye is given a
    // depth halfway into the clip volume, so that no near plane (an app's
    // may lie beyond the quad) or far plane clips the glare. Scaling p
    // would move neither its pixel nor its direction, only its depth; the
    // points behind the eye (w ≤ 0) are still clipped, and are off screen.
    var clip = view.clip_from_view * vec4<f32>(p, 1.0);
    clip.z = 0.5 * clip.w;
    return QuadOut(clip, p, g.layer, g.color * peak, s, e_u, e_v, scale_offset);
}

@fragment
fn glare_texels(in: QuadOut) -> @location(0) vec4<f32> {
    let d = normalize(in.view_position);
    let alpha = dot(d, in.e_u);
    let beta = dot(d, in.e_v);
    let gamma = dot(d, in.s);
    // Column N/2 at α = 0, row 0 at the top (+β).
    let uv = vec2<f32>(0.5) + vec2<f32>(alpha, -beta) * in.scale_offset.x + vec2<f32>(in.scale_offset.y);
    // Sampled before any branch: the mip level comes from the derivatives
    // of uv between neighbouring fragments.
    let t = textureSample(atlas, atlas_sampler, uv, in.layer).rgb;
    let inside = all(uv >= vec2<f32>(0.0)) && all(uv <= vec2<f32>(1.0)) && gamma > 0.0;
    let light = select(vec3<f32>(0.0), glare_finite_or_zero(in.rgb * t * gamma, view.max_value), inside);
    // Most of a quad holds no light (a multi-scale PSF is zero beyond its
    // streaks' bands and its reach): adding zero changes nothing, so its
    // blend (a read and a write of the target) is skipped.
    if all(light == vec3<f32>(0.0)) {
        discard;
    }
    return vec4<f32>(light, 0.0);
}
