// The Fresnel (or far-field) PSF around the FFT of fft.wgsl: chirp × mask
// with the ifftshift folded in, then the FFT passes, then |·|² with the
// fftshift folded in (the optics crate's propagate.rs conventions). The chirp is the optics crate's axis table,
// reduced mod 2π in f64 before the cast: chirp2d = chirp[y]·chirp[x].

// The FFT's field (fft.wgsl binds it at the same slot).
@group(0) @binding(0) var<storage, read_write> data: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> mask: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read> chirp: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read_write> intensity: array<f32>;

@group(1) @binding(0) var<uniform> psf: PsfParams;

@compute @workgroup_size(16, 16)
fn chirp_and_shift(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = psf.n;
    if id.x >= n || id.y >= n {
        return;
    }
    // Natural FFT index m holds centred sample (m + ⌊N/2⌋) mod N; z is the
    // PSF of a batch: its own mask, or slot 0's for one mask at several
    // wavelengths; one chirp table (same grid, wavelength and distance), or
    // its own wavelength's.
    let b = id.z * n * n;
    let m = select(b, 0u, (psf.flags & 1u) != 0u);
    let t = select(0u, id.z * n, (psf.flags & 2u) != 0u);
    let ys = (id.y + n / 2u) % n;
    let xs = (id.x + n / 2u) % n;
    data[b + id.y * n + id.x] = cmul(mask[m + ys * n + xs], cmul(chirp[t + ys], chirp[t + xs]));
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

// Spectral PSFs, summed in XYZ (or linear Rec.709) on the common grid, the
// shortest wavelength's (the optics crate's spectral::resample). In the far
// field the PSF above is computed once at the band's centre λc and rescaled
// to each wavelength (SpectralMethod::Rescale: I_λ(x) = (λc/λ)²·I_c(x·λc/λ),
// exact there); with the Fresnel phase each wavelength is a PSF of the
// batch of its own (SpectralMethod::PerWavelength, its |·|² unscaled), read
// from its slot. Per wavelength the CPU supplies, in f64 then rounded once:
// the index ratio λ_min/λ, the gain ((λc/λ)², or the wavelength's own
// (Δx²/(λd))²), the slot and the weight.

@group(0) @binding(6) var<storage, read> spectral: array<SpectralWeight>;
@group(0) @binding(7) var<storage, read_write> xyz_out: array<vec4<f32>>;

// Sample (x, y) of the common grid: Σ over wavelengths of the rescaled
// intensity × the wavelength's weight (XYZ, or linear Rec.709 where the
// CPU supplied M·XYZ: the same sum, the matrix applied per wavelength).
// PSF z of the batch reads its intensity from slot z onwards (the rescaled
// far field of each mask; a band transformed per wavelength is one PSF).
fn spectral_sum(x: u32, y: u32, z: u32) -> vec3<f32> {
    let n = psf.n;
    let c = f32(n / 2u);
    let last = f32(n - 1u);
    var acc = vec3<f32>(0.0);
    for (var w = 0u; w < psf.wavelengths; w += 1u) {
        let sw = spectral[w];
        let sy = c + (f32(y) - c) * sw.ratio;
        let sx = c + (f32(x) - c) * sw.ratio;
        if sy < 0.0 || sy > last || sx < 0.0 || sx > last {
            continue;
        }
        let iy = min(u32(floor(sy)), n - 2u);
        let ix = min(u32(floor(sx)), n - 2u);
        let fy = sy - f32(iy);
        let fx = sx - f32(ix);
        let i0 = (sw.slot + z) * n * n + iy * n + ix;
        let top = (1.0 - fx) * intensity[i0] + fx * intensity[i0 + 1u];
        let bottom = (1.0 - fx) * intensity[i0 + n] + fx * intensity[i0 + n + 1u];
        acc += sw.gain * ((1.0 - fy) * top + fy * bottom) * sw.xyz.xyz;
    }
    return acc;
}

@compute @workgroup_size(16, 16)
fn spectral_accumulate(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= psf.n || id.y >= psf.n {
        return;
    }
    let i = id.y * psf.n + id.x;
    let before = select(vec4<f32>(0.0), xyz_out[i], (psf.flags & 4u) != 0u);
    xyz_out[i] = before + vec4<f32>(spectral_sum(id.x, id.y, 0u), 0.0);
}

// The same sum in linear Rec.709, three values a sample one after another,
// as the glare bake reads a colour PSF, PSF z from value 3·z·N²: the
// spectral PSFs that stay on the GPU and are baked into their atlas slots.
@group(0) @binding(8) var<storage, read_write> rgb_out: array<f32>;

@compute @workgroup_size(16, 16)
fn spectral_accumulate_rgb(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= psf.n || id.y >= psf.n {
        return;
    }
    let v = spectral_sum(id.x, id.y, id.z);
    let i = 3u * (id.z * psf.n * psf.n + id.y * psf.n + id.x);
    // A band in several batches adds each batch's wavelengths.
    let add = (psf.flags & 4u) != 0u;
    rgb_out[i] = v.x + select(0.0, rgb_out[i], add);
    rgb_out[i + 1u] = v.y + select(0.0, rgb_out[i + 1u], add);
    rgb_out[i + 2u] = v.z + select(0.0, rgb_out[i + 2u], add);
}
