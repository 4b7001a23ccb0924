//! Analytic test apertures (with area-weighted edges) and the built-in
//! default mask of the command line.
//!
//! Every aperture is centred on the optical axis of the grid convention
//! (index ⌊N/2⌋, see [`crate::grid`]) and returned as real amplitude
//! transmittance in [0, 1], row-major.

/// A disc of `diameter` samples, each pixel weighted by the fraction of its
/// area inside the circle, estimated on `supersample`² sub-pixels.
pub fn disc(n: usize, diameter: f64, supersample: usize) -> Vec<f64> {
    let c = (n / 2) as f64;
    let r2 = (diameter / 2.0).powi(2);
    let s = supersample.max(1);
    let mut out = vec![0.0; n * n];
    for y in 0..n {
        for x in 0..n {
            let mut inside = 0usize;
            for sy in 0..s {
                for sx in 0..s {
                    let dy = y as f64 - c + (sy as f64 + 0.5) / s as f64 - 0.5;
                    let dx = x as f64 - c + (sx as f64 + 0.5) / s as f64 - 0.5;
                    inside += usize::from(dx * dx + dy * dy <= r2);
                }
            }
            out[y * n + x] = inside as f64 / (s * s) as f64;
        }
    }
    out
}

/// A `width_x` × `width_y` rectangle of whole samples. Its samples are
/// `c − ⌊w/2⌋ … c − ⌊w/2⌋ + w − 1`: symmetric about the axis for odd `w`.
pub fn rect(n: usize, width_x: usize, width_y: usize) -> Vec<f64> {
    let c = n / 2;
    let (x0, y0) = (c - width_x / 2, c - width_y / 2);
    let mut out = vec![0.0; n * n];
    for y in y0..y0 + width_y {
        out[y * n + x0..y * n + x0 + width_x].fill(1.0);
    }
    out
}

/// A grating of vertical bars along x with period `period` samples and a
/// 50 % duty cycle (`(x mod P) < P/2` open), filling the grid.
pub fn grating(n: usize, period: usize) -> Vec<f64> {
    (0..n * n).map(|i| if (i % n) % period < period / 2 { 1.0 } else { 0.0 }).collect()
}

/// Seed of the built-in glass (24301): [`WiperSystem::night_after_rain`]
/// with it is the glass every built-in mask, sweep and bench of this crate
/// and its command line is cut from.
///
/// [`WiperSystem::night_after_rain`]: crate::wiper::WiperSystem::night_after_rain
pub const BUILT_IN_GLASS_SEED: u64 = 0x5EED;

/// The built-in default mask: a streaked patch of residue arcs around a
/// wiper pivot, from the wiper model (see [`crate::wiper`]), inside a
/// circular pupil of the full patch width.
pub fn default_patch(n: usize) -> (Vec<f64>, f64) {
    let pupil_m = 6.0e-3;
    let pitch_m = pupil_m / n as f64;
    let glass = crate::wiper::WiperSystem::night_after_rain(BUILT_IN_GLASS_SEED);
    let amplitude = glass.micro_patch_amplitude(glass.default_patch_center_m(), pupil_m, n);
    let pupil = disc(n, n as f64, 4);
    (amplitude.iter().zip(&pupil).map(|(a, p)| a * p).collect(), pitch_m)
}
