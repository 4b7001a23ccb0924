//! Sample points for sources: the paper samples the source plane
//! uniformly and the spherical glass with spiral points.

use glam::DVec3;

/// `count` spiral points on the spherical cap of half-angle `half_angle_rad`
/// about +z (unit vectors). The generalised spiral of Rakhmanov, Saff &
/// Zhou (1994) as given by J. O'Rourke, *Computational Geometry in C*, 2nd
/// ed. (1998), §6.5 `spiral.c`: heights `h_k` evenly spaced, azimuth
/// advanced by `3.6/√(N·(1 − h_k²))`; on a cap, N is the count the whole
/// sphere would need at the same density.
pub fn spiral_cap(count: usize, half_angle_rad: f64) -> Vec<DVec3> {
    if count == 0 {
        return vec![];
    }
    if count == 1 {
        return vec![DVec3::Z];
    }
    let h_min = half_angle_rad.clamp(0.0, std::f64::consts::PI).cos();
    let area_fraction = (1.0 - h_min) / 2.0;
    let n_sphere = count as f64 / area_fraction.max(1e-12);
    let mut phi = 0.0f64;
    (0..count)
        .map(|k| {
            let h = 1.0 - (1.0 - h_min) * k as f64 / (count - 1) as f64;
            let s = (1.0 - h * h).max(0.0).sqrt();
            if k > 0 && s > 0.0 {
                phi = (phi + 3.6 / (n_sphere * (1.0 - h * h)).sqrt()).rem_euclid(std::f64::consts::TAU);
            }
            DVec3::new(s * phi.cos(), s * phi.sin(), h)
        })
        .collect()
}

/// An `n`×`n` uniform grid of points on a plane at `distance_m` ahead
/// (+z), spanning ±`half_extent_m`, cell centres.
pub fn uniform_plane(n: usize, half_extent_m: f64, distance_m: f64) -> Vec<DVec3> {
    let step = 2.0 * half_extent_m / n.max(1) as f64;
    (0..n * n)
        .map(|i| {
            let (y, x) = ((i / n) as f64 + 0.5, (i % n) as f64 + 0.5);
            DVec3::new(-half_extent_m + x * step, -half_extent_m + y * step, distance_m)
        })
        .collect()
}
