// Radix-2 Stockham FFT of one line per workgroup, in workgroup memory
// (E. Bainville, "OpenCL Fast Fourier Transform", radix-2 kernel: thread i,
// k = i & (p − 1), y[2i − k] = x0 + w·x1, y[2i − k + p] = x0 − w·x1, output
// in natural order after log2(N) passes). Twiddles come from a table
// computed in f64 on the CPU: WGSL's sin/cos are only promised to 2^-11
// (reliability.md §1.3), which would cost three decades of accuracy.
// Rows: line_stride = N, elem_stride = 1; columns: line_stride = 1,
// elem_stride = N. N is a power of two, 2 … 1024.

struct FftParams {
    n: u32,
    log2_n: u32,
    line_stride: u32,
    elem_stride: u32,
    inverse: u32,
    // Samples between the transforms of a batch (N²); workgroup y picks one.
    batch_stride: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<storage, read_write> data: array<vec2<f32>>;
// exp(−2πi·m/N) for m in 0 … N/2 − 1.
@group(0) @binding(1) var<storage, read> twiddles: array<vec2<f32>>;
@group(0) @binding(2) var<uniform> params: FftParams;

const WORKGROUP_SIZE: u32 = 256u;
const MAX_N: u32 = 1024u;

var<workgroup> ping: array<vec2<f32>, MAX_N>;
var<workgroup> pong: array<vec2<f32>, MAX_N>;

fn cmul(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

@compute @workgroup_size(256)
fn fft_lines(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    let n = params.n;
    let half = n / 2u;
    let base = wg.y * params.batch_stride + wg.x * params.line_stride;
    for (var i = li; i < n; i += WORKGROUP_SIZE) {
        ping[i] = data[base + i * params.elem_stride];
    }
    workgroupBarrier();
    var p = 1u;
    var from_ping = true;
    for (var s = 0u; s < params.log2_n; s += 1u) {
        for (var j = li; j < half; j += WORKGROUP_SIZE) {
            let k = j & (p - 1u);
            var a0: vec2<f32>;
            var a1: vec2<f32>;
            if from_ping {
                a0 = ping[j];
                a1 = ping[j + half];
            } else {
                a0 = pong[j];
                a1 = pong[j + half];
            }
            var w = twiddles[k * (n / (2u * p))];
            if params.inverse == 1u {
                w.y = -w.y;
            }
            let b = cmul(a1, w);
            let o = (j << 1u) - k;
            if from_ping {
                pong[o] = a0 + b;
                pong[o + p] = a0 - b;
            } else {
                ping[o] = a0 + b;
                ping[o + p] = a0 - b;
            }
        }
        workgroupBarrier();
        from_ping = !from_ping;
        p = p << 1u;
    }
    for (var i = li; i < n; i += WORKGROUP_SIZE) {
        var v: vec2<f32>;
        if from_ping {
            v = ping[i];
        } else {
            v = pong[i];
        }
        data[base + i * params.elem_stride] = v;
    }
}

// ---- Fresnel PSF: chirp × mask with the ifftshift folded in, then the FFT
// passes above, then |·|² with the fftshift folded in (optics crate's
// propagate.rs conventions). The chirp is the optics crate's axis table,
// reduced mod 2π in f64 before the cast: chirp2d = chirp[y]·chirp[x].

@group(0) @binding(3) var<storage, read> mask: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read> chirp: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read_write> intensity: array<f32>;

struct PsfParams {
    n: u32,
    scale: f32,
    // Wavelengths of the spectral accumulation (0 outside it).
    wavelengths: u32,
    _pad1: u32,
}

@group(1) @binding(0) var<uniform> psf: PsfParams;

@compute @workgroup_size(16, 16)
fn chirp_and_shift(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = psf.n;
    if id.x >= n || id.y >= n {
        return;
    }
    // Natural FFT index m holds centred sample (m + ⌊N/2⌋) mod N; z is the
    // mask of a batch (one chirp: same grid, wavelength and distance).
    let b = id.z * n * n;
    let ys = (id.y + n / 2u) % n;
    let xs = (id.x + n / 2u) % n;
    data[b + id.y * n + id.x] = cmul(mask[b + ys * n + xs], cmul(chirp[ys], chirp[xs]));
}

@compute @workgroup_size(16, 16)
fn shifted_intensity(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = psf.n;
    if id.x >= n || id.y >= n {
        return;
    }
    // Centred output k reads natural index (k + N − ⌊N/2⌋) mod N.
    let b = id.z * n * n;
    let sy = (id.y + n - n / 2u) % n;
    let sx = (id.x + n - n / 2u) % n;
    let v = data[b + sy * n + sx];
    intensity[b + id.y * n + id.x] = dot(v, v) * psf.scale;
}

// ---- Spectral far field: the PSF above, computed once at the band's
// centre λc, rescaled to each wavelength and summed in XYZ on the common
// grid (the optics crate's spectral::resample with SpectralMethod::Rescale:
// I_λ(x) = (λc/λ)²·I_c(x·λc/λ), exact in the far field). Per wavelength the
// CPU supplies, in f64 then rounded once: the index ratio λ_min/λ, the gain
// (λc/λ)² and the XYZ weight.

struct SpectralWeight {
    ratio: f32,
    gain: f32,
    _pad0: f32,
    _pad1: f32,
    xyz: vec4<f32>,
}

@group(0) @binding(6) var<storage, read> spectral: array<SpectralWeight>;
@group(0) @binding(7) var<storage, read_write> xyz_out: array<vec4<f32>>;

@compute @workgroup_size(16, 16)
fn spectral_accumulate(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = psf.n;
    if id.x >= n || id.y >= n {
        return;
    }
    let c = f32(n / 2u);
    let last = f32(n - 1u);
    var acc = vec3<f32>(0.0);
    for (var w = 0u; w < psf.wavelengths; w += 1u) {
        let sw = spectral[w];
        let sy = c + (f32(id.y) - c) * sw.ratio;
        let sx = c + (f32(id.x) - c) * sw.ratio;
        if sy < 0.0 || sy > last || sx < 0.0 || sx > last {
            continue;
        }
        let iy = min(u32(floor(sy)), n - 2u);
        let ix = min(u32(floor(sx)), n - 2u);
        let fy = sy - f32(iy);
        let fx = sx - f32(ix);
        let i0 = iy * n + ix;
        let top = (1.0 - fx) * intensity[i0] + fx * intensity[i0 + 1u];
        let bottom = (1.0 - fx) * intensity[i0 + n] + fx * intensity[i0 + n + 1u];
        acc += sw.gain * ((1.0 - fy) * top + fy * bottom) * sw.xyz.xyz;
    }
    xyz_out[id.y * n + id.x] = vec4<f32>(acc, 0.0);
}
