//! The glare pass against the light its PSF predicts: a lone point light
//! (no mesh, so the frame holds nothing but its glare) behind the default
//! windshield, rendered into a linear Rgba16Float target with no
//! tonemapping. The reference is computed here from the source's CPU PSF
//! and first principles, not from the pass or the atlas:
//!
//! - the light at the pupil E = I/(4πr²) lux (a point source of I lm);
//! - the glare as drawn: the PSF's unit-sum samples w_i with the core
//!   removed (and the window tapered where the PSF is a single window),
//!   times the glass's transmittance T and the patch's transmitted
//!   fraction τ;
//! - the samples a grid of pitch Δθ in the direction cosines (α, β) about
//!   the light's direction s (the far field's coordinates), sample (column
//!   c, row r) at α = (c − N/2)·Δθ along the view's right (e_x, the view's
//!   +x off s) and β = (N/2 − r)·Δθ up (e_y = e_x × s), so along the
//!   direction α·e_x + β·e_y + γ·s, γ = √(1 − α² − β²); whatever the
//!   angle, a sample's light is its share of the light;
//! - each pixel of a pinhole camera of vertical field of view 45° a solid
//!   angle (2·tan(22.5°)/h)²/(1 + X² + Y²)^{3/2} (X, Y its image-plane
//!   coordinates at unit focal length).
//!
//! So Σ pixels HDR luminance × Ω_pixel = exposure · E · T · τ · Σ_i w_i over
//! the samples in the frame, and the light's centroid on screen is the
//! samples' centroid projected.
//!
//! How much of a streak thinner than a pixel the frame keeps depends on
//! where it falls between pixel centres (the GPU samples the mip chain at
//! the pixel's footprint): the light is checked at four sub-pixel
//! positions, each and on average.

use bevy::camera::{Exposure, RenderTarget};
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::prelude::*;
use bevy::render::render_resource::TextureFormat;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::test_utils::HeadlessRenderer;
use bevy_windshield_diffraction::{GlareInstances, GlarePsf};
use std::sync::Arc;

/// The light, camera space (metres): 3° off the view axis, as the README's
/// headlight; moved by `LIGHT_STEPS_M` for the other sub-pixel positions.
const LIGHT_M: Vec3 = Vec3::new(-1.5, -0.5, -30.0);
/// A third of a pixel apart at 30 m (a pixel is 0.17° at 480 × 270).
const LIGHT_STEPS_M: [Vec3; 4] =
    [Vec3::ZERO, Vec3::new(0.03, 0.021, 0.0), Vec3::new(0.06, 0.042, 0.0), Vec3::new(0.09, 0.063, 0.0)];
/// Its intensity, lumens (a low beam towards the driver, 500 cd).
const LIGHT_LM: f32 = 4.0 * std::f32::consts::PI * 500.0;
/// The night drive's exposure.
const EV100: f32 = 2.5;

/// One HDR frame (linear RGBA f32 per pixel, row-major) of the light at
/// `light_m` through `shield`, and the PSF and transmittance the frame drew
/// it with.
fn frame(shield: Windshield, light_m: Vec3, w: usize, h: usize) -> (Vec<[f32; 4]>, Arc<GlarePsf>, f32) {
    let mut r = HeadlessRenderer::with_format(w as u32, h as u32, TextureFormat::Rgba16Float, move |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame);
        let world = app.world_mut();
        world.spawn((PointLight { intensity: LIGHT_LM, ..default() }, Transform::from_translation(light_m)));
        world.spawn((
            Camera3d::default(),
            // Black around the glare: the frame holds its light alone.
            Camera { clear_color: ClearColorConfig::Custom(Color::BLACK), ..default() },
            RenderTarget::Image(target.into()),
            Exposure { ev100: EV100 },
            Tonemapping::None,
            DebandDither::Disabled,
            shield,
        ));
    });
    // Until the source's PSF holds for three frames (its reach settled).
    let mut held = (None::<Arc<GlarePsf>>, 0);
    for _ in 0..200 {
        r.step().unwrap();
        let world = r.world_mut();
        let psf = world.query::<&GlareInstances>().iter(world).find_map(|g| g.sources.first().map(|s| s.psf.clone()));
        match (psf, &held.0) {
            (Some(p), Some(q)) if Arc::ptr_eq(&p, q) => held.1 += 1,
            (p, _) => held = (p, 0),
        }
        if held.0.is_some() && held.1 >= 3 {
            break;
        }
    }
    assert!(held.1 >= 3, "the source's PSF never held");
    r.capture(0);
    r.step().unwrap();
    let bytes = r.take_captured().unwrap().remove(0).1;
    let world = r.world_mut();
    let glare = world.query::<&GlareInstances>().iter(world).next().unwrap().clone();
    let s = glare.sources.first().expect("the source is drawn");
    assert!(Arc::ptr_eq(&s.psf, held.0.as_ref().unwrap()), "the frame drew the PSF that held");
    let hdr = bytes
        .chunks_exact(8)
        .map(|p| std::array::from_fn(|c| half::f16::from_le_bytes([p[2 * c], p[2 * c + 1]]).to_f32()))
        .collect();
    (hdr, s.psf.clone(), s.transmittance)
}

/// Rec.709 luminance of linear RGB (IEC 61966-2-1).
fn luma(c: [f32; 3]) -> f64 {
    0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64
}

/// What the frame should hold: the glare's light (lux at the pupil after
/// exposure, i.e. Σ HDR luminance × Ω_pixel) and its centroid in pixels,
/// from `psf` by the module's formulas; and the fraction of its light that
/// falls outside the frame.
fn predicted(psf: &GlarePsf, transmittance: f32, light_m: Vec3, w: usize, h: usize) -> (f64, [f64; 2], f64) {
    let n = psf.n;
    let c = n / 2;
    let k = psf.core_half_width;
    let sample = |i: usize| -> f64 {
        if (i / n).abs_diff(c) <= k && (i % n).abs_diff(c) <= k {
            return 0.0;
        }
        let taper = if psf.edge_taper { crate::support::window_taper(i, n) } else { 1.0 };
        let rgb = match &psf.rgb {
            Some(rgb) => rgb[i],
            None => [psf.intensity[i]; 3],
        };
        luma(rgb) * taper
    };
    let exposure = Exposure { ev100: EV100 }.exposure() as f64;
    let r2 = light_m.length_squared() as f64;
    let lux = LIGHT_LM as f64 / (4.0 * std::f64::consts::PI * r2);
    let scale = exposure * lux * transmittance as f64 * psf.transmitted_fraction as f64;
    // Sample (row, col) looks along α·e_x + β·e_y + γ·s: projected by the
    // pinhole.
    let dir = light_m.as_dvec3().normalize();
    let e_x = (bevy::math::DVec3::X - dir.x * dir).normalize();
    let e_y = e_x.cross(dir);
    let (t, aspect) = ((22.5f64).to_radians().tan(), w as f64 / h as f64);
    let pitch = psf.angular_pitch_rad;
    let (mut light, mut mx, mut my, mut outside) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..n * n {
        let v = sample(i);
        if v == 0.0 {
            continue;
        }
        let (alpha, beta) = (((i % n) as f64 - c as f64) * pitch, -((i / n) as f64 - c as f64) * pitch);
        let gamma = (1.0 - alpha * alpha - beta * beta).max(0.0).sqrt();
        let p = alpha * e_x + beta * e_y + gamma * dir;
        let lit = scale * v;
        let (ndc_x, ndc_y) = ((p.x / -p.z) / (t * aspect), (p.y / -p.z) / t);
        let (x, y) = ((1.0 + ndc_x) / 2.0 * w as f64, (1.0 - ndc_y) / 2.0 * h as f64);
        // The frame shows the samples that land in it.
        if !(0.0..w as f64).contains(&x) || !(0.0..h as f64).contains(&y) {
            outside += lit;
            continue;
        }
        light += lit;
        mx += lit * x;
        my += lit * y;
    }
    (light, [mx / light, my / light], outside / (light + outside))
}

/// The light the frame holds (Σ luminance × Ω_pixel) and its centroid in
/// pixels (pixel centres at +0.5).
fn measured(hdr: &[[f32; 4]], w: usize, h: usize) -> (f64, [f64; 2]) {
    let t = (22.5f64).to_radians().tan();
    let side = 2.0 * t / h as f64;
    let (mut light, mut mx, mut my) = (0.0, 0.0, 0.0);
    for (i, p) in hdr.iter().enumerate() {
        let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        let (px, py) = ((x - w as f64 / 2.0) * side, (h as f64 / 2.0 - y) * side);
        let omega = side * side / (1.0 + px * px + py * py).powf(1.5);
        let lit = luma([p[0], p[1], p[2]]) * omega;
        light += lit;
        mx += lit * x;
        my += lit * y;
    }
    (light, [mx / light, my / light])
}

/// The default glare, drawn by the glare pass from a PSF made on the CPU
/// and from one made (and baked) on the GPU, holds the light its CPU PSF
/// predicts: within 2.5 % at each of four sub-pixel positions and 1 % on
/// their average (measured: −1.9 to +1.8 % each, −0.8 % on average),
/// centred where the samples project within a quarter of a pixel (0.13 px).
/// Nothing else in the frame is lit, every value is finite, and the source
/// is far below the f16 clamp.
#[test]
fn the_glare_pass_draws_the_light_its_psf_predicts() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let (w, h) = (480usize, 270usize);
    let mut ratios = [Vec::new(), Vec::new()];
    for step in LIGHT_STEPS_M {
        let at = LIGHT_M + step;
        let (cpu_frame, cpu_psf, transmittance) =
            frame(Windshield { psf_compute: PsfCompute::Cpu, ..Windshield::default() }, at, w, h);
        assert!(!cpu_psf.is_resident() && !cpu_psf.intensity.is_empty());
        let (want, want_at, outside) = predicted(&cpu_psf, transmittance, at, w, h);
        let (gpu_frame, gpu_psf, _) =
            frame(Windshield { psf_compute: PsfCompute::Gpu, ..Windshield::default() }, at, w, h);
        eprintln!(
            "light at {at}: {}² samples at {:.3e} rad, {:.2} % of its light outside the frame; the GPU's PSF resident: {}",
            cpu_psf.n,
            cpu_psf.angular_pitch_rad,
            100.0 * outside,
            gpu_psf.is_resident()
        );
        for (k, (name, hdr)) in [("CPU PSF", &cpu_frame), ("GPU PSF", &gpu_frame)].into_iter().enumerate() {
            assert!(hdr.iter().flatten().all(|v| v.is_finite() && *v >= 0.0), "{name}: a non-finite or negative value");
            let brightest = hdr.iter().map(|p| luma([p[0], p[1], p[2]])).fold(0.0, f64::max);
            assert!(
                brightest > 0.0 && brightest < 0.1 * bevy_windshield_diffraction::MAX_GLARE_HDR_VALUE as f64,
                "{name}: brightest {brightest}, not near the clamp"
            );
            let (got, at) = measured(hdr, w, h);
            eprintln!(
                "  {name}: {got:.4e} lux after exposure against {want:.4e} predicted ({:+.3} %); centroid ({:.2}, {:.2}) px against ({:.2}, {:.2})",
                100.0 * (got / want - 1.0),
                at[0],
                at[1],
                want_at[0],
                want_at[1]
            );
            assert!((got / want - 1.0).abs() <= 0.025, "{name}: {got} against {want}");
            let off = ((at[0] - want_at[0]).powi(2) + (at[1] - want_at[1]).powi(2)).sqrt();
            assert!(off <= 0.25, "{name}: the glare's centroid is {off:.2} px from its PSF's");
            ratios[k].push(got / want);
        }
    }
    for (name, r) in ["CPU PSF", "GPU PSF"].iter().zip(&ratios) {
        let mean = r.iter().sum::<f64>() / r.len() as f64;
        eprintln!("{name}: {:+.3} % on average over the four positions", 100.0 * (mean - 1.0));
        assert!((mean - 1.0).abs() <= 0.01, "{name}: {mean} of the predicted light on average");
    }
}
