// Convolution glare: the HDR frame convolved with one glare PSF by FFT.
//
// 1. bright_pass: the view's HDR texels, box-averaged over s×s blocks, into
//    two complex fields, a = R + iG and b = B + i0, zero-padded to N×N.
// 2. (fft.wgsl) forward FFT of a and b in place.
// 3. multiply: each field's two real channels separated by Hermitian
//    symmetry, X1(k) = (Z(k) + Z*(−k))/2, X2(k) = (Z(k) − Z*(−k))/(2i)
//    (Press et al., Numerical Recipes, 3rd ed., §12.3 "two real FFTs at
//    once"), times the kernel's channels separated the same way, recombined
//    Y = X1·K1 + i·X2·K2 and conjugated.
// 4. (fft.wgsl) forward FFT again: FFT(conj Y) = N²·conj(IFFT Y), so the
//    composite reads R = Re a / N², G = −Im a / N², B = Re b / N² (the
//    convolutions of real images with real kernels are real).
// 5. composite: a fullscreen triangle adds the result into the HDR target
//    (blend One + One), bilinear from the s-times coarser grid.

const LUMA: vec3<f32> = vec3<f32>(0.2126, 0.7152, 0.0722);
// Largest finite f16: the HDR target holds nothing brighter.
const F16_MAX: f32 = 65504.0;

// Shaders may assume floats are finite (WGSL §15.7), so `x != x` can be
// folded away: non-finite values are found by their exponent bits.
fn finite_or_zero(v: vec3<f32>, max_value: f32) -> vec3<f32> {
    let bits = bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u);
    let ok = bits != vec3<u32>(0x7f800000u);
    return select(vec3<f32>(0.0), clamp(v, vec3<f32>(0.0), vec3<f32>(max_value)), ok);
}

@group(0) @binding(0) var hdr: texture_2d<f32>;
@group(0) @binding(1) var<storage, read_write> bright_a: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read_write> bright_b: array<vec2<f32>>;
@group(0) @binding(3) var<uniform> bright_params: ConvParams;

@compute @workgroup_size(16, 16)
fn bright_pass(@builtin(global_invocation_id) id: vec3<u32>) {
    let p = bright_params;
    if id.x >= p.n || id.y >= p.n {
        return;
    }
    var rgb = vec3<f32>(0.0);
    if id.x < p.width && id.y < p.height {
        var count = 0u;
        for (var dy = 0u; dy < p.downsample; dy += 1u) {
            for (var dx = 0u; dx < p.downsample; dx += 1u) {
                let px = id.xy * p.downsample + vec2<u32>(dx, dy);
                if px.x < p.view_w && px.y < p.view_h {
                    let c = textureLoad(hdr, vec2<u32>(p.origin_x, p.origin_y) + px, 0).rgb;
                    rgb += finite_or_zero(c, F16_MAX);
                    count += 1u;
                }
            }
        }
        rgb /= f32(max(count, 1u));
        let l = dot(rgb, LUMA);
        rgb = select(vec3<f32>(0.0), rgb * ((l - p.threshold) / l), l > p.threshold && l > 0.0);
    }
    let i = id.y * p.n + id.x;
    bright_a[i] = rgb.xy;
    bright_b[i] = vec2<f32>(rgb.z, 0.0);
}

@group(0) @binding(0) var<storage, read_write> field: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read> kernel: array<vec2<f32>>;
@group(0) @binding(2) var<uniform> multiply_params: ConvParams;

@compute @workgroup_size(16, 16)
fn multiply(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = multiply_params.n;
    if id.x >= n || id.y >= n {
        return;
    }
    let k = id.y * n + id.x;
    let m = ((n - id.y) % n) * n + (n - id.x) % n;
    // The thread of the smaller index does the pair (k, −k): each reads
    // both, so neither may be written before both are read.
    if m < k {
        return;
    }
    let z = field[k];
    let zm = conj(field[m]);
    let w = kernel[k];
    let wm = conj(kernel[m]);
    let x1 = 0.5 * (z + zm);
    let x2 = -mul_i(0.5 * (z - zm));
    let k1 = 0.5 * (w + wm);
    let k2 = -mul_i(0.5 * (w - wm));
    let p1 = cmul(x1, k1);
    let p2 = cmul(x2, k2);
    // At −k the real channels' spectra are the conjugates.
    field[k] = conj(p1 + mul_i(p2));
    if m != k {
        field[m] = conj(conj(p1) + mul_i(conj(p2)));
    }
}

@group(0) @binding(0) var<storage, read> out_a: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read> out_b: array<vec2<f32>>;
@group(0) @binding(2) var<uniform> composite_params: ConvParams;

struct FullscreenOut {
    @builtin(position) position: vec4<f32>,
}

@vertex
fn fullscreen(@builtin(vertex_index) v: u32) -> FullscreenOut {
    // One triangle over the viewport: (−1,−1), (3,−1), (−1,3).
    let uv = vec2<f32>(f32((v << 1u) & 2u), f32(v & 2u));
    return FullscreenOut(vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0));
}

fn cell(x: i32, y: i32) -> vec3<f32> {
    let p = composite_params;
    let cx = clamp(x, 0, i32(p.width) - 1);
    let cy = clamp(y, 0, i32(p.height) - 1);
    let i = u32(cy) * p.n + u32(cx);
    return vec3<f32>(out_a[i].x, -out_a[i].y, out_b[i].x);
}

@fragment
fn composite(in: FullscreenOut) -> @location(0) vec4<f32> {
    let p = composite_params;
    let texel = in.position.xy - vec2<f32>(f32(p.origin_x), f32(p.origin_y));
    let g = texel / f32(p.downsample) - 0.5;
    let g0 = floor(g);
    let f = g - g0;
    let x = i32(g0.x);
    let y = i32(g0.y);
    let top = mix(cell(x, y), cell(x + 1, y), f.x);
    let bottom = mix(cell(x, y + 1), cell(x + 1, y + 1), f.x);
    let rgb = mix(top, bottom, f.y) * p.inv_n2;
    return vec4<f32>(finite_or_zero(rgb, p.max_value), 0.0);
}
