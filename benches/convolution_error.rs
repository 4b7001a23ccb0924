//! What the convolution mode's shift invariance costs in accuracy (the accuracy
//! per-source vs convolution point; a benchmark, not a test). A source off
//! the view axis gets, in `GlareMode::Convolution`, the kernel of the glass
//! on the axis instead of its own patch and incidence. For sources at a
//! range of angles this prints the relative L2 difference of the two glare
//! patterns (Airy core left out, as drawn), the difference in the light
//! they pass (gain T·τ), and the CPU time of one per-source PSF, which the
//! per-source mode pays per changed source (the convolution's GPU time per
//! frame is `benches/gpu_convolution.rs`).
//!
//! `cargo bench --bench convolution_error` (no GPU needed).

use bevy::prelude::*;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::{GlarePsf, psf_towards};

fn glare(psf: &GlarePsf) -> Vec<f64> {
    let (n, c) = (psf.n, psf.n / 2);
    psf.intensity
        .iter()
        .enumerate()
        .map(|(i, v)| if (i / n).abs_diff(c) <= 2 && (i % n).abs_diff(c) <= 2 { 0.0 } else { *v as f64 })
        .collect()
}

fn rel_l2(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

fn main() {
    println!("Sources off the view axis: their own PSF (per-source mode) vs the view axis's (convolution mode).");
    println!();
    println!(
        "| preset | source direction | glass point moved, mm | rel-L2 of the glare | gain error | per-source PSF CPU ms |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, settings) in [("interactive", Windshield::INTERACTIVE), ("balanced", Windshield::BALANCED)] {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, AssetPlugin::default())).init_asset::<Image>();
        app.add_plugins(WindshieldDiffractionPlugin);
        let cam = app.world_mut().spawn((settings.clone(), GlobalTransform::IDENTITY, Projection::default())).id();
        app.update();
        let world = app.world();
        let spectrum = SourceSpectrumKind::Equal;
        let axis = psf_towards(world, cam, Vec3::NEG_Z, spectrum).expect("the view axis crosses the glass").unwrap();
        let (kernel, kernel_gain) = (glare(&axis.psf), axis.transmittance * axis.psf.transmitted_fraction);
        for (label, yaw_deg, pitch_deg) in [
            ("on axis", 0.0f32, 0.0f32),
            ("1° left", 1.0, 0.0),
            ("2° left", 2.0, 0.0),
            ("5° left", 5.0, 0.0),
            ("10° left", 10.0, 0.0),
            ("20° left", 20.0, 0.0),
            ("5° right", -5.0, 0.0),
            ("5° down", 0.0, -5.0),
            ("10° down", 0.0, -10.0),
        ] {
            let dir = Quat::from_euler(EulerRot::YXZ, yaw_deg.to_radians(), pitch_deg.to_radians(), 0.0) * Vec3::NEG_Z;
            let Some(Ok(source)) = psf_towards(world, cam, dir, spectrum) else {
                println!("| {name} | {label} | - | misses the glass | - | - |");
                continue;
            };
            let mut times: Vec<f32> = (0..5)
                .filter_map(|_| psf_towards(world, cam, dir, spectrum).and_then(|r| r.ok()).map(|s| s.psf.compute_s))
                .collect();
            times.sort_by(f32::total_cmp);
            let moved_mm = 1e3 * (source.glass_uv_m - axis.glass_uv_m).length();
            let psf = &source.psf;
            let gain = source.transmittance * psf.transmitted_fraction;
            let comparable = psf.n == axis.psf.n && psf.angular_pitch_rad == axis.psf.angular_pitch_rad;
            let err = if comparable { format!("{:.3}", rel_l2(&kernel, &glare(psf))) } else { "grids differ".into() };
            println!(
                "| {name} | {label} | {moved_mm:.0} | {err} | {:+.2e} | {:.1} |",
                (kernel_gain - gain) / gain,
                1e3 * times[times.len() / 2]
            );
        }
    }
}
