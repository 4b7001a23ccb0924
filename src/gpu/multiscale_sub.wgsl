// The multi-scale PSF's sub-patch levels on the GPU, as the optics crate's
// multiscale::multiscale_psf computes them on the CPU where no blade has
// streaked the glass (its module docs state the model): each level 1…L is
// the mean of `count` sub-patches' mean-removed, Hann-windowed periodograms
// (P. D. Welch, IEEE Trans. Audio Electroacoust. 15:70, 1967), the tent's
// damping divided out, read bilinearly at each drawn sample's angle and
// weighted by the level's share of that angle; the focused observer
// weights each sub-patch towards the directions that look through it.
//
// Passes, in order, after the residue pass has written every sub-patch
// (residue.wgsl) and ms_gather has written level 0 (multiscale.wgsl):
// ms_sub_load (each sub-patch's weighted mean removed, the window applied,
// into the transforms' buffer), the batched FFT (fft.wgsl), ms_sub_density
// (the periodogram in place, its real part), ms_sub_gather (added into the
// drawn grid). Every pass runs a batch of PSFs of one shape (workgroup z
// the PSF), each reading its own MsSubParams (common.wgsl).

@group(0) @binding(0) var<storage, read> sps: array<MsSubParams>;
// The batch's residue patches; this PSF's sub-patches from its patch_base.
@group(0) @binding(1) var<storage, read> patches: array<vec2<f32>>;
// The sub-patches windowed, transformed in place, then their densities.
@group(0) @binding(2) var<storage, read_write> spectra: array<vec2<f32>>;
// Each sub-patch's azimuth on the glass, radians, PSF after PSF.
@group(0) @binding(3) var<storage, read> azimuths: array<f32>;
@group(0) @binding(4) var<storage, read_write> glass: array<f32>;

// The PSF of the batch this invocation works on (set first by each entry point).
var<private> pb: u32;

var<workgroup> red: array<vec2<f32>, 256>;

const PI: f32 = 3.14159265358979;

// Sample j's Hann weight of m, sin²(π(j + ½)/m), as the CPU's window.
fn hann(j: u32, m: u32) -> f32 {
    let s = sin(PI * (f32(j) + 0.5) / f32(m));
    return s * s;
}

// Sample i's weight of the separable window over an m² sub-patch.
fn window(i: u32, m: u32) -> f32 {
    return hann(i / m, m) * hann(i % m, m);
}

// One workgroup a sub-patch (x) of a PSF (z): its window-weighted mean
// field, then (t − mean)·w into the transforms' buffer.
@compute @workgroup_size(256)
fn ms_sub_load(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    pb = wid.z;
    let m = sps[pb].m;
    let mm = m * m;
    let src = sps[pb].patch_base + wid.x * mm;
    let dst = sps[pb].fft_base + wid.x * mm;
    var acc = vec2<f32>(0.0);
    for (var i = li; i < mm; i += 256u) {
        acc += patches[src + i] * window(i, m);
    }
    red[li] = acc;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if li < s {
            red[li] += red[li + s];
        }
        workgroupBarrier();
    }
    let mean = red[0] / sps[pb].hann_sum;
    for (var i = li; i < mm; i += 256u) {
        spectra[dst + i] = (patches[src + i] - mean) * window(i, m);
    }
}

// Each transformed sample (x) of a sub-patch (y) of a PSF (z): |z|² times
// the level's norm over the tent's sinc⁴, in the real part. Samples beyond
// the tent's first half band (the series' range) are set to 0: no drawn
// angle inside a level's band reads them.
@compute @workgroup_size(256)
fn ms_sub_density(@builtin(global_invocation_id) id: vec3<u32>) {
    pb = id.z;
    let m = sps[pb].m;
    if id.x >= m * m {
        return;
    }
    let level = id.y / sps[pb].count;
    let at = sps[pb].fft_base + id.y * m * m + id.x;
    let my = signed_index(id.x / m, m);
    let mx = signed_index(id.x % m, m);
    let x = sps[pb].pi_over_m * sqrt(f32(my * my + mx * mx));
    var d = 0.0;
    if x <= 0.5 * PI {
        let z = spectra[at];
        d = dot(z, z) * sps[pb].norm[level / 4u][level % 4u] / sinc4(x);
    }
    spectra[at] = vec2<f32>(d, 0.0);
}

// Level l's outer angle (0: level 0's), drawn samples.
fn edge(l: u32) -> f32 {
    return sps[pb].edges[l / 4u][l % 4u];
}

// The weight of level l ≥ 1 at θ drawn samples, as the CPU's level_weight:
// the blend below its inner edge less the next level's, the last one's up
// to the reach.
fn sub_weight(l: u32, theta: f32) -> f32 {
    let lo = edge(l - 1u);
    let hi = edge(l);
    let rise = ramp(theta, sps[pb].blend_start * lo, lo);
    if l == sps[pb].levels {
        return select(0.0, rise, theta <= hi);
    }
    return rise - ramp(theta, sps[pb].blend_start * hi, hi);
}

// A sub-patch's density at signed DFT index (y, x), 0 outside its grid.
fn texel(base: u32, m: u32, y: i32, x: i32) -> f32 {
    let n = i32(m);
    let half = n / 2;
    if y < -half || y >= half || x < -half || x >= half {
        return 0.0;
    }
    return spectra[base + u32(((y + n) % n) * n + (x + n) % n)].x;
}

// A sub-patch's density at fractional index (fy, fx), bilinear.
fn density_at(base: u32, m: u32, fy: f32, fx: f32) -> f32 {
    let y0 = floor(fy);
    let x0 = floor(fx);
    let wy = fy - y0;
    let wx = fx - x0;
    let iy = i32(y0);
    let ix = i32(x0);
    return (texel(base, m, iy, ix) * (1.0 - wx) + texel(base, m, iy, ix + 1) * wx) * (1.0 - wy)
        + (texel(base, m, iy + 1, ix) * (1.0 - wx) + texel(base, m, iy + 1, ix + 1) * wx) * wy;
}

// Each drawn sample (x, y) of a PSF (z): every level's share of its angle
// times the mean (or the focused observer's weighted mean) of the level's
// sub-patches there, added to what level 0 drew. Nothing beyond the reach
// and nothing at the centre sample, the core's.
@compute @workgroup_size(16, 16)
fn ms_sub_gather(@builtin(global_invocation_id) id: vec3<u32>) {
    pb = id.z;
    let n = sps[pb].out_n;
    if id.x >= n || id.y >= n {
        return;
    }
    let c = i32(n / 2u);
    let ix = i32(id.x) - c;
    let iy = i32(id.y) - c;
    let r2 = ix * ix + iy * iy;
    if r2 == 0 || r2 > c * c {
        return;
    }
    let x = f32(ix);
    let y = f32(iy);
    let theta = sqrt(f32(r2));
    // The direction on the glass of this angle: (u, v) = (column, −row).
    let phi = atan2(-y, x);
    let m = sps[pb].m;
    let count = sps[pb].count;
    var sum = 0.0;
    for (var l = 1u; l <= sps[pb].levels; l++) {
        let w = sub_weight(l, theta);
        if w == 0.0 {
            continue;
        }
        let g = sps[pb].pitch[(l - 1u) / 4u][(l - 1u) % 4u];
        var acc = 0.0;
        var wsum = 0.0;
        for (var k = 0u; k < count; k++) {
            let p = (l - 1u) * count + k;
            var wk = 1.0;
            if sps[pb].von_mises != 0u {
                let a = azimuths[pb * sps[pb].levels * count + p];
                wk = exp(sps[pb].kappa * (cos(phi - a) - 1.0));
            }
            acc += wk * density_at(sps[pb].fft_base + p * m * m, m, y / g, x / g);
            wsum += wk;
        }
        sum += w * acc / wsum;
    }
    glass[pb * n * n + id.y * n + id.x] += sum;
}
