//! Analytic test apertures (with area-weighted edges) and the built-in
//! default mask of the command line.
//!
//! Every aperture is centred on the optical axis of the grid convention
//! (index ⌊N/2⌋, see [`crate::grid`]) and returned as real amplitude
//! transmittance in [0, 1], row-major.

/// A disc of `diameter` samples, each pixel weighted by the fraction of its
/// area inside the circle, estimated on `supersample`² sub-pixels: sub-pixel
/// `(sx, sy)` of pixel `(x, y)` sits at `d = p − ⌊n/2⌋ + (s + ½)/S − ½` on
/// each axis and counts where `dx² + dy² ≤ (diameter/2)²`.
///
/// For each row of sub-pixels the count runs over the interval of columns
/// inside, found from a square root and then settled with that very test
/// (which is monotone in |dx|, rounding included), so the values are those
/// of testing every sub-pixel, in O(n·S) tests instead of O(n²·S²): the
/// plugin makes a 512² pupil for every PSF whose mask the CPU makes.
pub fn disc(n: usize, diameter: f64, supersample: usize) -> Vec<f64> {
    let c = (n / 2) as f64;
    let r2 = (diameter / 2.0).powi(2);
    let s = supersample.max(1);
    let frac = |k: usize| (k as f64 + 0.5) / s as f64;
    // The sub-pixel's offset, in the order of operations that defines it.
    let d = |p: usize, k: usize| p as f64 - c + frac(k) - 0.5;
    let inside = |dx: f64, dy: f64| dx * dx + dy * dy <= r2;
    let mut out = vec![0.0; n * n];
    if n == 0 {
        return out;
    }
    // Sub-pixels inside per pixel of one row, as a running sum of the
    // columns where each sub-row's interval starts (+1) and ends (−1).
    let mut marks = vec![0i64; n + 1];
    let column = |v: f64| v.round().clamp(0.0, (n - 1) as f64) as usize;
    for y in 0..n {
        marks.fill(0);
        for sy in 0..s {
            let dy = d(y, sy);
            for sx in 0..s {
                // dx = x − (c − frac + ½) up to rounding: the column nearest
                // 0, then the columns nearest ±reach.
                let zero_at = c - frac(sx) + 0.5;
                let Some(mid) = [column(zero_at), column(zero_at).saturating_sub(1), column(zero_at) + 1]
                    .into_iter()
                    .find(|&x| x < n && inside(d(x, sx), dy))
                else {
                    continue;
                };
                let reach = (r2 - dy * dy).max(0.0).sqrt();
                let (mut lo, mut hi) = (column(zero_at - reach).min(mid), column(zero_at + reach).max(mid));
                // Settle each end with the test itself: widen while the next
                // column is inside, narrow while this one is not.
                while lo > 0 && inside(d(lo - 1, sx), dy) {
                    lo -= 1;
                }
                while !inside(d(lo, sx), dy) {
                    lo += 1;
                }
                while hi + 1 < n && inside(d(hi + 1, sx), dy) {
                    hi += 1;
                }
                while !inside(d(hi, sx), dy) {
                    hi -= 1;
                }
                marks[lo] += 1;
                marks[hi + 1] -= 1;
            }
        }
        let mut count = 0i64;
        for (x, o) in out[y * n..(y + 1) * n].iter_mut().enumerate() {
            count += marks[x];
            *o = count as f64 / (s * s) as f64;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition itself: every sub-pixel tested.
    fn disc_by_definition(n: usize, diameter: f64, supersample: usize) -> Vec<f64> {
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

    /// Bit for bit the definition, for odd and even sides, discs smaller
    /// than a sub-pixel, larger than the grid, and of every supersampling
    /// whose offsets round (3, 5, 7) or not (1, 2, 4, 8).
    #[test]
    fn the_interval_disc_is_the_disc_by_definition() {
        for n in [1usize, 2, 3, 7, 16, 17, 64, 101, 256] {
            for diameter in [0.0, 1e-9, 0.3, 1.0, 2.5, n as f64 / 2.0, n as f64 - 0.7, n as f64, n as f64 + 3.0] {
                for s in [1usize, 2, 3, 4, 5, 7, 8] {
                    let (got, want) = (disc(n, diameter, s), disc_by_definition(n, diameter, s));
                    assert!(got == want, "n {n}, diameter {diameter}, supersample {s}");
                }
            }
        }
        assert!(disc(0, 3.0, 2).is_empty());
    }
}
