//! The two reuse tolerances as accuracy knobs. The plugin keeps a source's
//! PSF until the source's glass point has moved more than a quarter of the
//! pupil or its incidence has changed by more than
//! `Windshield::incidence_tolerance_rad` (0.5°). Each tolerance here is the
//! error of the kept PSF against a fresh one where the source is now, on the
//! glare as drawn (the multi-scale default, its core left out, both drawn on
//! the fresh PSF's grid), against how often a moving source then needs a
//! new PSF: once per tolerance of travel.

use crate::glare_sweep::{Drawn, compare, drawn_from};
use serde_json::{Value, json};
use windshield_optics::glass::oblique::{ObliqueView, foreshorten_glare};
use windshield_optics::masks;
use windshield_optics::multiscale::{GlareGrid, MultiScale, multiscale_psf};
use windshield_optics::wiper::WiperSystem;

/// Incidence of the sweep's source, degrees: straight ahead through the
/// default windshield's 60° rake.
const INCIDENCE_DEG: f64 = 60.0;

/// A density grid as (angle y, angle x, energy) samples.
fn samples(density: &[f64], n: usize, pitch: f64) -> Vec<(f64, f64, f64)> {
    let c = (n / 2) as f64;
    let omega = pitch * pitch;
    density
        .iter()
        .enumerate()
        .filter(|(_, v)| **v != 0.0)
        .map(|(k, v)| (((k / n) as f64 - c) * pitch, ((k % n) as f64 - c) * pitch, v * omega))
        .collect()
}

/// The glass grid seen at `incidence_deg` in the plane of incidence.
fn seen(grid: &GlareGrid, incidence_deg: f64) -> (Vec<f64>, f64) {
    let view = ObliqueView { incidence_rad: incidence_deg.to_radians(), azimuth_rad: 0.0 };
    foreshorten_glare(&grid.psf_sr, grid.n, grid.angular_pitch_rad, view).expect("a valid view")
}

/// Kept against fresh, on the fresh grid: one row of the table and its JSON.
fn row(
    knob: &str,
    setting: String,
    per: String,
    kept: &(Vec<f64>, f64),
    fresh: &(Vec<f64>, f64),
    n: usize,
    reach_deg: f64,
) -> (String, Value) {
    let d = Drawn { n, pitch: fresh.1 };
    let a = drawn_from(&samples(&kept.0, n, kept.1), d);
    let b = drawn_from(&samples(&fresh.0, n, fresh.1), d);
    let (bins, energy, de, vis) = compare(&a, &b, d, reach_deg);
    let md = format!(
        "| {knob} | {setting} | {per} | {:.1} % | {:+.1} % | {:.2} | {:.1} % |\n",
        100.0 * bins,
        100.0 * energy,
        de,
        100.0 * vis
    );
    (
        md,
        json!({"knob": knob, "setting": setting, "recomputes": per, "max_bin_error": bins, "energy_error": energy, "delta_e": de, "delta_e_visible": vis}),
    )
}

/// The sweep: a Markdown section and its JSON rows.
pub fn sweep(quick: bool) -> (Value, String) {
    let glass = WiperSystem::night_after_rain(masks::BUILT_IN_GLASS_SEED);
    let reach_deg: f64 = if quick { 2.5 } else { 6.4 };
    let ms =
        MultiScale { reach_rad: reach_deg.to_radians(), out_n: if quick { 128 } else { 256 }, ..MultiScale::DEFAULT };
    let center = glass.default_patch_center_m();
    let kept = multiscale_psf(&glass, center, &ms).expect("the built-in patch");
    let n = kept.n;
    let pupil_mm = ms.pupil_m * 1e3;
    let mut md = format!(
        "## Reuse tolerances (reach {reach_deg}°)\n\n\
         A kept PSF against a fresh one where the source now is, on the glare as drawn (the multi-scale default, \
         its core left out, both drawn on the fresh PSF's grid, seen at {INCIDENCE_DEG}° incidence). A source \
         moving across the glass (or turning through incidence) needs one new PSF per tolerance of travel. The \
         plugin's defaults: a quarter of the pupil ({:.1} mm) and 0.5°.\n\n\
         | knob | tolerance | new PSFs | bins | energy | ΔE* | ΔE* > 2.3 |\n|---|---|---|---|---|---|---|\n",
        pupil_mm / 4.0
    );
    let mut rows = Vec::new();
    let kept_seen = seen(&kept, INCIDENCE_DEG);
    let fractions: &[f64] = if quick { &[0.25, 1.0] } else { &[0.125, 0.25, 0.5, 1.0] };
    for &f in fractions {
        // Across the glass along +u, the way oncoming lights cross it.
        let moved = [center[0] + f * ms.pupil_m, center[1]];
        let fresh = multiscale_psf(&glass, moved, &ms).expect("inside the glass");
        let per = format!("{:.0} per metre of travel", 1.0 / (f * ms.pupil_m));
        let (line, json) = row(
            "glass point",
            format!("{f} pupil ({:.2} mm)", f * pupil_mm),
            per,
            &kept_seen,
            &seen(&fresh, INCIDENCE_DEG),
            n,
            reach_deg,
        );
        md += &line;
        rows.push(json);
    }
    let steps: &[f64] = if quick { &[0.5, 2.0] } else { &[0.25, 0.5, 1.0, 2.0] };
    for &step in steps {
        let per = format!("{:.0} per 10° of turn", 10.0 / step);
        let (line, json) =
            row("incidence", format!("{step}°"), per, &kept_seen, &seen(&kept, INCIDENCE_DEG + step), n, reach_deg);
        md += &line;
        rows.push(json);
    }
    md += "\nHow many PSFs a second this asks of the plugin depends on how fast the lights cross the glass: \
           the glass tolerance is `Windshield::glass_tolerance_pupils`, and the night drive's summary counts \
           the PSFs it needed at each (`night_drive --glass-tolerance-pupils T`, docs/ACCURACY.md).\n\n";
    (json!(rows), md)
}
