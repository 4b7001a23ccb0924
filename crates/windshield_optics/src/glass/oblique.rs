//! How the glass's tilt reshapes the PSF: a residue patch seen along a ray
//! at incidence θ is foreshortened by cos θ along the plane of incidence,
//! so its diffraction pattern stretches by 1/cos θ along that direction
//! (docs/PHYSICS.md §3, first order; the paper's tilted-glass effect).
//!
//! The projected aperture (on the plane perpendicular to the ray, same
//! grid as the patch) is `p(a, b) = m(a/cosθ·e_a + b·e_b)`, with `e_a` the
//! unit direction of the plane of incidence in the patch's (x, y) frame
//! (at `azimuth_rad` from +x; rows run along +y) and `e_b` ⟂ `e_a`; `m` is
//! interpolated bilinearly (complex), 0 outside the patch. A uniform glass
//! path adds a constant phase, which leaves the intensity unchanged; the
//! curved shell's lens power, (n−1)·t/(R(R+t)) ≈ 1.6e-4 D for 5 mm at 4 m,
//! changes the phase across a 6 mm pupil by ~0.01 rad and is neglected.

use crate::error::{OpticsError, in_range};
use crate::grid::Field;
use crate::propagate::{Method, Propagation, Propagator, Psf};
use crate::real::Real;
use rustfft::num_complex::Complex;

/// The direction a patch is seen from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObliqueView {
    /// Angle between the ray and the glass normal, radians (0 ≤ θ < 89°).
    pub incidence_rad: f64,
    /// Direction of the plane of incidence in the patch, radians from +x.
    pub azimuth_rad: f64,
}

impl ObliqueView {
    /// Straight through the glass.
    pub const NORMAL: ObliqueView = ObliqueView { incidence_rad: 0.0, azimuth_rad: 0.0 };

    /// Checks the fields.
    pub fn validate(&self) -> Result<Self, OpticsError> {
        in_range("incidence_rad", self.incidence_rad, 0.0, 89f64.to_radians(), "between 0 and 89 degrees")?;
        in_range("azimuth_rad", self.azimuth_rad, -7.0, 7.0, "finite, within ±7 rad")?;
        Ok(*self)
    }
}

/// The patch as seen along the ray (see the module docs). Normal
/// incidence returns the patch unchanged, bit for bit.
pub fn foreshorten<T: Real>(mask: &Field<T>, view: ObliqueView) -> Result<Field<T>, OpticsError> {
    let view = view.validate()?;
    if view.incidence_rad == 0.0 {
        return Ok(mask.clone());
    }
    let grid = mask.grid();
    let n = grid.n();
    let c = grid.center() as f64;
    let (sa, ca) = view.azimuth_rad.sin_cos();
    let stretch = 1.0 / view.incidence_rad.cos();
    let src = mask.data();
    let zero = Complex::new(T::zero(), T::zero());
    let at = |y: isize, x: isize| {
        if y < 0 || x < 0 || y >= n as isize || x >= n as isize { zero } else { src[y as usize * n + x as usize] }
    };
    let mut out = vec![zero; n * n];
    let one = T::one();
    // In tiles of 32 × 32 output samples: a stretched, turned row of the
    // output reads the source along a slanted line that crosses hundreds of
    // rows, a new cache line every sample or two; a tile reads a compact
    // patch of the source instead (4 MB of f64 source at 512², far more
    // than the caches, read in order tile by tile).
    const TILE: usize = 32;
    for ti in (0..n).step_by(TILE) {
        for tj in (0..n).step_by(TILE) {
            for i in ti..(ti + TILE).min(n) {
                for j in tj..(tj + TILE).min(n) {
                    let (x, y) = (j as f64 - c, i as f64 - c);
                    let (a, b) = (x * ca + y * sa, -x * sa + y * ca);
                    let a = a * stretch;
                    let (gx, gy) = (a * ca - b * sa + c, a * sa + b * ca + c);
                    let (x0, y0) = (gx.floor(), gy.floor());
                    let (fx, fy) = (T::of_f64(gx - x0), T::of_f64(gy - y0));
                    let (x0, y0) = (x0 as isize, y0 as isize);
                    // Inside the grid (all but a rim), the four samples directly.
                    let (p, q, r, t) = if x0 >= 0 && y0 >= 0 && ((x0 + 1) as usize) < n && ((y0 + 1) as usize) < n {
                        let k = y0 as usize * n + x0 as usize;
                        (src[k], src[k + 1], src[k + n], src[k + n + 1])
                    } else {
                        (at(y0, x0), at(y0, x0 + 1), at(y0 + 1, x0), at(y0 + 1, x0 + 1))
                    };
                    out[i * n + j] = (p * (one - fx) + q * fx) * (one - fy) + (r * (one - fx) + t * fx) * fy;
                }
            }
        }
    }
    Field::try_new(grid, out)
}

/// The PSF of `mask` seen at `view`: the foreshortened patch propagated.
pub fn oblique_psf<T: Real>(
    propagator: &mut Propagator<T>,
    mask: &Field<T>,
    view: ObliqueView,
    prop: Propagation,
    method: Method,
) -> Result<Psf<T>, OpticsError> {
    let seen = foreshorten(mask, view)?;
    propagator.psf(&seen, prop, method)
}

/// A glare density on an `n`² angular grid of pitch `pitch_rad`, seen
/// along an oblique ray: the patch foreshortened by cos θ along the plane
/// of incidence stretches its far field by 1/cos θ there (the first-order
/// effect of [`foreshorten`]). The view's grid has the
/// same samples at pitch `pitch_rad / cos θ`, so that it holds all of the
/// stretched glare; each glass sample's light is splatted bilinearly where
/// the stretch takes it (energy kept, and a streak one sample wide stays
/// whole where sampling the glass grid would step along it). Returns the
/// view's density and pitch.
pub fn foreshorten_glare(
    density: &[f64],
    n: usize,
    pitch_rad: f64,
    view: ObliqueView,
) -> Result<(Vec<f64>, f64), OpticsError> {
    let view = view.validate()?;
    if density.len() != n * n {
        return Err(OpticsError::SizeMismatch { name: "glare density", expected: n * n, got: density.len() });
    }
    if view.incidence_rad == 0.0 {
        return Ok((density.to_vec(), pitch_rad));
    }
    let (sa, ca) = view.azimuth_rad.sin_cos();
    let squash = view.incidence_rad.cos();
    let c = (n / 2) as f64;
    // Glass samples cover pitch², view samples (pitch/cos θ)².
    let gain = squash * squash;
    let mut out = vec![0.0; n * n];
    for (k, d) in density.iter().enumerate() {
        if *d == 0.0 {
            continue;
        }
        // In view samples: along the plane the glass's index itself, across
        // it the glass's × cos θ.
        let (x, y) = ((k % n) as f64 - c, (k / n) as f64 - c);
        let (a, b) = (x * ca + y * sa, -x * sa + y * ca);
        let b = b * squash;
        let (vx, vy) = (a * ca - b * sa + c, a * sa + b * ca + c);
        let (x0, y0) = (vx.floor(), vy.floor());
        let (fx, fy) = (vx - x0, vy - y0);
        for (dy, wy) in [(0.0, 1.0 - fy), (1.0, fy)] {
            for (dx, wx) in [(0.0, 1.0 - fx), (1.0, fx)] {
                let (yy, xx) = (y0 + dy, x0 + dx);
                if yy >= 0.0 && xx >= 0.0 && yy < n as f64 && xx < n as f64 {
                    out[yy as usize * n + xx as usize] += d * gain * wy * wx;
                }
            }
        }
    }
    Ok((out, pitch_rad / squash))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;

    /// Each output sample by the definition, one after another in row order.
    fn foreshorten_by_definition(mask: &Field<f64>, view: ObliqueView) -> Vec<Complex<f64>> {
        let n = mask.grid().n();
        let c = mask.grid().center() as f64;
        let (sa, ca) = view.azimuth_rad.sin_cos();
        let stretch = 1.0 / view.incidence_rad.cos();
        let at = |y: f64, x: f64| {
            if y < 0.0 || x < 0.0 || y >= n as f64 || x >= n as f64 {
                Complex::new(0.0, 0.0)
            } else {
                mask.data()[y as usize * n + x as usize]
            }
        };
        let mut out = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (j as f64 - c, i as f64 - c);
                let a = (x * ca + y * sa) * stretch;
                let b = -x * sa + y * ca;
                let (gx, gy) = (a * ca - b * sa + c, a * sa + b * ca + c);
                let (x0, y0) = (gx.floor(), gy.floor());
                let (fx, fy) = (gx - x0, gy - y0);
                out.push(
                    (at(y0, x0) * (1.0 - fx) + at(y0, x0 + 1.0) * fx) * (1.0 - fy)
                        + (at(y0 + 1.0, x0) * (1.0 - fx) + at(y0 + 1.0, x0 + 1.0) * fx) * fy,
                );
            }
        }
        out
    }

    /// The tiled loop and its interior fast path give the
    /// definition's values bit for bit: sides that are and are not whole
    /// tiles, views that read past every edge, a phase-carrying field.
    #[test]
    fn foreshorten_is_the_bilinear_definition_bit_for_bit() {
        for n in [5usize, 32, 33, 100] {
            let data = (0..n * n)
                .map(|k| Complex::from_polar(0.2 + 0.8 * ((k * 7919) % 101) as f64 / 100.0, k as f64 * 0.37))
                .collect();
            let mask = Field::try_new(Grid::try_new(n, 1e-5).unwrap(), data).unwrap();
            for (incidence_deg, azimuth_rad) in [(0.0, 0.0), (30.0, 0.3), (62.0, -1.2), (85.0, 2.5)] {
                let view = ObliqueView { incidence_rad: f64::to_radians(incidence_deg), azimuth_rad };
                let got = foreshorten(&mask, view).unwrap();
                let want =
                    if incidence_deg == 0.0 { mask.data().to_vec() } else { foreshorten_by_definition(&mask, view) };
                assert!(got.data() == want.as_slice(), "n {n}, view {view:?}");
            }
        }
    }
}
