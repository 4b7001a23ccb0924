//! The glare as drawn: a PSF's samples with the Airy core removed and the
//! window's edge tapered, and its peak-normalised Rgba16Float texture with
//! a mip chain. Shared by the per-source glare pass (CPU PSFs' atlas
//! slots) and the convolution kernel.
//!
//! The central 5×5 samples (the Airy core, ±2.5 λ/D) are left out: that is
//! the direct image of the source, which the scene renders itself.

use super::GlarePsf;
use windshield_optics::storage::rgba16f_mip_chain;

/// Largest value a glare pass quad (or the convolution) writes into the HDR
/// target (after the camera's exposure). Bevy's HDR target is Rgba16Float
/// (max 65 504): a brighter sum stores Inf, which comes out of tonemapping
/// black. A quarter of the range leaves room for two overlapping clamped
/// quads and as much of the scene's own light again (half, 32 768, did not:
/// two such quads alone sum to 65 536); the display
/// saturates long before (1.0 is white).
pub const MAX_GLARE_HDR_VALUE: f32 = 16_384.0;

/// The PSF's glare per sample, linear RGB, with the unit-sum normalisation
/// of [`GlarePsf`]: the core (the direct image the scene renders, the
/// central (2·core_half_width + 1)² samples) removed, and for a
/// single-window PSF a radial cos² taper over the window's outer 40 % (zero
/// beyond the inscribed circle) so that its square edge never shows. A
/// multi-scale PSF is drawn untapered: it ends at its reach.
pub(crate) fn glare_weights(psf: &GlarePsf) -> Vec<[f32; 3]> {
    let n = psf.n;
    let c = n / 2;
    let (k, tapered) = (psf.core_half_width, psf.edge_taper);
    let taper = |i: usize| {
        if !tapered {
            return 1.0;
        }
        let (y, x) = ((i / n) as f32 - c as f32, (i % n) as f32 - c as f32);
        let r = (x * x + y * y).sqrt() / c as f32;
        if r <= 0.6 {
            1.0
        } else if r >= 1.0 {
            0.0
        } else {
            (std::f32::consts::FRAC_PI_2 * (r - 0.6) / 0.4).cos().powi(2)
        }
    };
    let core = |i: usize| (i / n).abs_diff(c) <= k && (i % n).abs_diff(c) <= k;
    let weight = |i: usize, v: [f32; 3]| {
        let t = if core(i) { 0.0 } else { taper(i) };
        [v[0] * t, v[1] * t, v[2] * t]
    };
    match &psf.rgb {
        Some(rgb) => rgb.iter().enumerate().map(|(i, v)| weight(i, *v)).collect(),
        None => psf.intensity.iter().enumerate().map(|(i, v)| weight(i, [*v; 3])).collect(),
    }
}

/// The Rgba16Float bytes of a PSF's glare texture (the [`glare_weights`]
/// over their peak) with their mip chain, and the peak. Each level is the 2×2
/// mean of the one above: a 1024² PSF drawn on a quad 20 pixels wide is
/// then sampled from a level near its footprint, and keeps the light of
/// streaks thinner than a pixel (sampled from level 0 alone it speckled
/// and lost a third of its light in `tests/headless_render/render.rs`).
pub(crate) fn psf_texture(psf: &GlarePsf) -> (Vec<u8>, f32) {
    let weights = glare_weights(psf);
    // The peak of the untapered glare (the core left out), kept in f32.
    let (n, c, k) = (psf.n, psf.n / 2, psf.core_half_width);
    let core = |i: usize| (i / n).abs_diff(c) <= k && (i % n).abs_diff(c) <= k;
    let peak = match &psf.rgb {
        Some(rgb) => rgb.iter().enumerate().filter(|(i, _)| !core(*i)).flat_map(|(_, v)| *v).fold(0.0f32, f32::max),
        None => psf.intensity.iter().enumerate().filter(|(i, _)| !core(*i)).map(|(_, v)| *v).fold(0.0f32, f32::max),
    };
    let inv = if peak > 0.0 { 1.0 / peak } else { 0.0 };
    let level: Vec<[f32; 3]> = weights.iter().map(|v| v.map(|c| c * inv)).collect();
    (rgba16f_mip_chain(&level, n), peak)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A PSF spanning 1e5 : 1 and more (the headlight-to-background ratio
    /// of a night scene) survives the Rgba16Float texture: no Inf or NaN, 1e-5 ×
    /// peak is not flushed to zero, and each texel is within f16's half
    /// ulp (2⁻¹¹ relative, 2⁻²⁵ absolute for subnormals) of value/peak ×
    /// taper. The peak's own scale stays in f32 (the material's emissive).
    #[test]
    fn psf_textures_keep_a_1e5_to_1_range_within_f16_rounding() {
        let n = 64;
        let mut intensity = vec![0.0f32; n * n];
        for (i, v) in intensity.iter_mut().enumerate() {
            // Decades from 1e-7 to 1 across the grid, one at 3e30.
            *v = 10f32.powf(-7.0 * ((i * 37) % (n * n)) as f32 / (n * n) as f32);
        }
        intensity[5] = 3e30;
        let psf = GlarePsf::new(n, 1e-4, intensity.clone(), None, 0.5);
        let (data, peak) = psf_texture(&psf);
        assert_eq!(peak, 3e30, "the peak's scale is kept in f32");
        let c = n / 2;
        for (i, v) in intensity.iter().enumerate() {
            let got = half::f16::from_le_bytes([data[8 * i], data[8 * i + 1]]).to_f32();
            assert!(got.is_finite() && got >= 0.0, "texel {i}: {got}");
            let (y, x) = ((i / n) as f32 - c as f32, (i % n) as f32 - c as f32);
            let r = (x * x + y * y).sqrt() / c as f32;
            let taper = if r <= 0.6 {
                1.0
            } else if r >= 1.0 {
                0.0
            } else {
                (std::f32::consts::FRAC_PI_2 * (r - 0.6) / 0.4).cos().powi(2)
            };
            let core = (i / n).abs_diff(c) <= 2 && (i % n).abs_diff(c) <= 2;
            let want = if core { 0.0 } else { v / peak * taper };
            assert!((got - want).abs() <= want * 2f32.powi(-11) + 2f32.powi(-25), "texel {i}: {got} vs {want}");
        }
        // Peak-normalised to the brightest texel (the usual case): 1e-5 of
        // it is an f16 subnormal (below 6.1e-5), kept to ±3e-8 × peak (0.3 %
        // of itself), never zero; far below the f32 bound of 2e-6 × peak.
        let mut psf = psf;
        psf.intensity[5] = 1.0;
        let (data, peak) = psf_texture(&psf);
        assert_eq!(peak, 1.0);
        for (i, v) in psf.intensity.iter().enumerate() {
            let got = half::f16::from_le_bytes([data[8 * i], data[8 * i + 1]]).to_f32();
            let (y, x) = ((i / n) as f32 - c as f32, (i % n) as f32 - c as f32);
            let core = (i / n).abs_diff(c) <= 2 && (i % n).abs_diff(c) <= 2;
            if !core && (x * x + y * y).sqrt() / (c as f32) <= 0.6 && *v >= 1e-5 {
                assert!(got > 0.0 && (got - v).abs() <= v * 2f32.powi(-11) + 2f32.powi(-25), "texel {i}: {got} vs {v}");
            }
        }
        // The mip chain: every level down to 1×1, each keeping the light.
        let texels: usize = (0..windshield_optics::storage::mip_levels(n)).map(|k| (n >> k) * (n >> k)).sum();
        assert_eq!(data.len(), texels * 8);
        let level_sum = |k: usize| {
            let start: usize = (0..k).map(|j| (n >> j) * (n >> j)).sum();
            let side = n >> k;
            (start..start + side * side)
                .map(|i| half::f16::from_le_bytes([data[8 * i + 2], data[8 * i + 3]]).to_f64())
                .sum::<f64>()
                * (1 << (2 * k)) as f64
        };
        for k in 1..7 {
            let (a, b) = (level_sum(0), level_sum(k));
            assert!((a - b).abs() <= 2e-3 * a, "level {k} keeps the light: {b} vs {a}");
        }
    }
}
