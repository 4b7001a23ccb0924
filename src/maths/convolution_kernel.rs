//! The convolution mode's kernel: a PSF's drawn glare splatted onto the
//! convolution's cell grid, with its energy kept.

use super::GlarePsf;
use super::psf_texture::glare_weights;
use bevy::math::{Mat4, UVec2};

/// The kernel of `psf` on cells of `cells_per_rad` (x right, y down) per
/// radian of view angle, N×N in wrap-around order, as the two complex
/// fields `[R + iG, B + i0]` of [`crate::gpu::GlareConvolver::set_kernel`]: each PSF
/// sample (core removed, tapered: the drawn glare of [`super::psf_texture`]) splatted bilinearly
/// into the cells around its angle, each channel scaled to `gain` × its
/// share outside the core. Small-angle (the window spans a few degrees).
pub fn convolution_kernel(psf: &GlarePsf, gain: f32, cells_per_rad: [f32; 2], n: usize) -> [Vec<[f32; 2]>; 2] {
    let mut k = [vec![[0.0f32; 2]; n * n], vec![[0.0f32; 2]; n * n]];
    let weights = glare_weights(psf);
    // Each channel's total over the whole PSF, core included.
    let mut total = [0.0f64; 3];
    match &psf.rgb {
        Some(rgb) => rgb.iter().for_each(|v| (0..3).for_each(|c| total[c] += v[c] as f64)),
        None => total = [psf.intensity.iter().map(|v| *v as f64).sum::<f64>(); 3],
    }
    let scale = total.map(|t| if t > 0.0 && t.is_finite() { gain as f64 / t } else { 0.0 });
    let (m, c) = (psf.n, (psf.n / 2) as f64);
    let pitch = psf.angular_pitch_rad;
    let wrap = |v: i64| v.rem_euclid(n as i64) as usize;
    for (i, w) in weights.iter().enumerate() {
        if w.iter().all(|v| *v <= 0.0 || !v.is_finite()) {
            continue;
        }
        let fx = ((i % m) as f64 - c) * pitch * cells_per_rad[0] as f64;
        let fy = ((i / m) as f64 - c) * pitch * cells_per_rad[1] as f64;
        let (x0, y0) = (fx.floor(), fy.floor());
        let (ax, ay) = (fx - x0, fy - y0);
        for (dx, dy, share) in
            [(0, 0, (1.0 - ax) * (1.0 - ay)), (1, 0, ax * (1.0 - ay)), (0, 1, (1.0 - ax) * ay), (1, 1, ax * ay)]
        {
            let cell = wrap(y0 as i64 + dy) * n + wrap(x0 as i64 + dx);
            let v = |ch: usize| (w[ch].max(0.0) as f64 * scale[ch] * share) as f32;
            k[0][cell][0] += v(0);
            k[0][cell][1] += v(1);
            k[1][cell][0] += v(2);
        }
    }
    k
}

/// Texels per radian of view angle at the view's centre, (x, y), for a
/// perspective projection; None for orthographic or degenerate ones.
pub(crate) fn texels_per_rad(clip_from_view: Mat4, size: UVec2) -> Option<[f32; 2]> {
    if clip_from_view.w_axis.w == 1.0 {
        return None; // orthographic: no angles to scatter over
    }
    let t = [clip_from_view.x_axis.x * size.x as f32 / 2.0, clip_from_view.y_axis.y * size.y as f32 / 2.0];
    t.iter().all(|v| v.is_finite() && *v > 0.0).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn psf(n: usize, rgb: bool) -> GlarePsf {
        // A streak along x through the centre, plus a faint floor.
        let c = n / 2;
        let mut intensity: Vec<f32> =
            (0..n * n).map(|i| if i / n == c { 1.0 / (1.0 + (i % n).abs_diff(c) as f32) } else { 1e-6 }).collect();
        intensity[c * n + c] = 50.0; // the core
        let total: f32 = intensity.iter().sum();
        intensity.iter_mut().for_each(|v| *v /= total);
        let rgb = rgb.then(|| intensity.iter().map(|v| [*v * 1.2, *v, *v * 0.8]).collect());
        GlarePsf::new(n, 1e-4, intensity, rgb, 0.9)
    }

    /// The kernel's channels each sum to gain × the share of the light
    /// outside the core (the splat neither loses nor makes light), none at
    /// the origin, and a streak along x stays along x.
    #[test]
    fn kernels_keep_the_scattered_energy_and_the_streak_direction() {
        for rgb in [false, true] {
            let p = psf(128, rgb);
            let weights = glare_weights(&p);
            let n = 256;
            // 0.37 cells per sample: splats land between cells.
            let k = convolution_kernel(&p, 0.8, [3700.0, 3700.0], n);
            let sums = [
                k[0].iter().map(|z| z[0] as f64).sum::<f64>(),
                k[0].iter().map(|z| z[1] as f64).sum::<f64>(),
                k[1].iter().map(|z| z[0] as f64).sum::<f64>(),
            ];
            for (ch, sum) in sums.iter().enumerate() {
                let (outside, all) = match &p.rgb {
                    Some(rgb) => (
                        weights.iter().map(|w| w[ch] as f64).sum::<f64>(),
                        rgb.iter().map(|v| v[ch] as f64).sum::<f64>(),
                    ),
                    None => (weights.iter().map(|w| w[ch] as f64).sum(), p.intensity.iter().map(|v| *v as f64).sum()),
                };
                let want = 0.8 * outside / all;
                assert!((sum - want).abs() <= 1e-5 * want, "rgb {rgb} channel {ch}: {sum} vs {want}");
            }
            assert!(k[1].iter().all(|z| z[1] == 0.0), "B + i0");
            assert_eq!(k[0][0], [0.0, 0.0], "the core is the scene's own image");
            let (mut along, mut across) = (0.0, 0.0);
            for (i, z) in k[0].iter().enumerate() {
                let (x, y) = ((i % n) as i64, (i / n) as i64);
                let (x, y) =
                    (if x > n as i64 / 2 { x - n as i64 } else { x }, if y > n as i64 / 2 { y - n as i64 } else { y });
                along += z[1] as f64 * (x * x) as f64;
                across += z[1] as f64 * (y * y) as f64;
            }
            assert!(along > 20.0 * across, "streak along x: {along} vs {across}");
        }
    }

    #[test]
    fn opaque_and_broken_psfs_give_empty_kernels() {
        let mut p = psf(64, false);
        p.intensity.iter_mut().for_each(|v| *v = 0.0);
        let k = convolution_kernel(&p, 1.0, [1000.0; 2], 64);
        assert!(k.iter().flatten().all(|z| *z == [0.0, 0.0]));
        let mut p = psf(64, false);
        p.intensity[3] = f32::NAN;
        let k = convolution_kernel(&p, 1.0, [1000.0; 2], 64);
        assert!(k.iter().flatten().all(|z| z[0].is_finite() && z[1].is_finite()), "a NaN sample poisons nothing");
    }

    #[test]
    fn angles_come_from_perspective_projections_only() {
        let p = Mat4::perspective_infinite_reverse_rh(std::f32::consts::FRAC_PI_3, 16.0 / 9.0, 0.1);
        let t = texels_per_rad(p, UVec2::new(1280, 720)).unwrap();
        // f = 360 / tan(30°) = 623.5 texels per radian, both axes.
        assert!((t[0] - 623.5).abs() < 0.1 && (t[1] - 623.5).abs() < 0.1, "{t:?}");
        assert_eq!(texels_per_rad(Mat4::orthographic_rh(-1.0, 1.0, -1.0, 1.0, 0.0, 1.0), UVec2::new(10, 10)), None);
        assert_eq!(texels_per_rad(Mat4::ZERO, UVec2::new(10, 10)), None);
    }
}
