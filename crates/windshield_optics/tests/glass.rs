//! The windshield's geometry: Snell, Fresnel, air, the two surfaces, the
//! foreshortened PSF, and even source sampling (docs/PHYSICS.md §6).

use glam::DVec3;
use windshield_optics::glass::fresnel::{Interface, brewster_rad, critical_rad, refract};
use windshield_optics::glass::index::{Air, soda_lime_glass};
use windshield_optics::glass::oblique::{ObliqueView, foreshorten, oblique_psf};
use windshield_optics::glass::{Blocked, GlassIndex, Surface, Windshield};
use windshield_optics::sampling::{spiral_cap, uniform_plane};
use windshield_optics::{Field, Grid, Method, Propagation, Propagator};

fn at_angle(deg: f64) -> DVec3 {
    let a = deg.to_radians();
    DVec3::new(a.sin(), 0.0, -a.cos())
}

/// n = 1.52 at normal incidence: R = ((n−1)/(n+1))² = 0.042580, T = 0.957420
/// per surface (1e-5, docs/PHYSICS.md §6 F35); Brewster 56.66° with R_p < 1e-10;
/// critical angle glass → air 41.140° ± 0.01°, beyond it TIR, not NaN.
#[test]
fn fresnel_brewster_and_critical_angles() {
    let normal = DVec3::Z;
    let Interface::Refracted { transmittance, .. } = refract(-DVec3::Z, normal, 1.0, 1.52) else { panic!() };
    assert!((transmittance - 0.957420).abs() < 1e-5, "T = {transmittance}");
    let b = brewster_rad(1.0, 1.52);
    assert!((b.to_degrees() - 56.66).abs() < 0.01);
    let Interface::Refracted { reflectance_p, .. } = refract(at_angle(b.to_degrees()), normal, 1.0, 1.52) else {
        panic!()
    };
    assert!(reflectance_p < 1e-10, "R_p at Brewster = {reflectance_p:e}");
    let c = critical_rad(1.52, 1.0).unwrap().to_degrees();
    assert!((c - 41.140).abs() < 0.01, "critical angle {c}");
    assert!(matches!(refract(at_angle(c + 0.1), normal, 1.52, 1.0), Interface::TotalInternalReflection { .. }));
    assert!(critical_rad(1.0, 1.52).is_none(), "air -> glass has no TIR");
    // Unpolarised T per surface from the table of docs/PHYSICS.md §3 (1e-3).
    for (deg, want) in [(45.0, 0.947), (60.0, 0.908), (70.0, 0.825), (80.0, 0.609), (89.0, 0.095)] {
        let Interface::Refracted { transmittance, .. } = refract(at_angle(deg), normal, 1.0, 1.52) else { panic!() };
        assert!((transmittance - want).abs() < 1e-3, "{deg}°: {transmittance}");
    }
    // Grazing: finite, not NaN.
    let Interface::Refracted { transmittance, direction, .. } =
        refract(DVec3::new(1.0, 0.0, -1e-9).normalize(), normal, 1.0, 1.52)
    else {
        panic!()
    };
    assert!(transmittance.is_finite() && direction.is_finite() && transmittance < 1e-6);
}

/// A flat parallel slab: exit direction = entry direction (1e-12) and the
/// lateral shift is t·sin(θ − θt)/cos θt (1e-12·t) at 0…89.9° (F37).
#[test]
fn flat_slab_keeps_the_direction_and_shifts_by_the_textbook_amount() {
    let t = 5e-3;
    let shield = Windshield {
        inner: Surface::Plane { point_m: DVec3::new(0.0, 0.0, 0.5), normal: DVec3::Z },
        thickness_m: t,
        center_m: DVec3::new(0.0, 0.0, 0.5),
        half_extent_m: 1e6,
        glass: GlassIndex::Constant(1.52),
    };
    let vacuum = Air { temperature_c: 15.0, pressure_pa: 50_000.0, water_vapour_pa: 0.0 };
    for deg in [0.0f64, 30.0, 60.0, 65.0, 70.0, 80.0, 89.9] {
        let a = deg.to_radians();
        let d = DVec3::new(a.sin(), 0.0, a.cos());
        let tr = shield.trace(d, 550e-9, &vacuum).unwrap().unwrap();
        assert!((tr.exit_direction - d).length() < 1e-12, "{deg}°: exit {:?}", tr.exit_direction);
        let (n_glass, n_air) = tr.indices;
        let theta_t = (n_air * a.sin() / n_glass).asin();
        let want = t * (a - theta_t).sin() / theta_t.cos();
        assert!(
            (tr.lateral_shift_m - want).abs() < 1e-12 * t.max(want),
            "{deg}°: shift {} vs {want}",
            tr.lateral_shift_m
        );
    }
}

/// Curved shell: normal incidence at the pole is undeviated; a ray traced
/// back from outside along the exit returns along the entry (reciprocity);
/// misses, back-facing rays and TIR are reported, never NaN.
#[test]
fn curved_shell_traces_and_reports_blocked_rays() {
    let shield = Windshield::curved_raked().validate().unwrap();
    let Surface::Sphere { center_m, .. } = shield.inner else { panic!() };
    let air = Air::STANDARD;
    // Along the radius through the eye: normal incidence, undeviated.
    let radial = (-center_m).normalize();
    let tr = shield.trace(radial, 550e-9, &air).unwrap().unwrap();
    assert!(tr.inner_incidence_rad < 1e-7 && (tr.exit_direction - radial).length() < 1e-12);
    // Straight ahead: 60° at the glass, deviated slightly by the curvature.
    let tr = shield.trace(DVec3::Z, 587.6e-9, &air).unwrap().unwrap();
    assert!((tr.inner_incidence_rad.to_degrees() - 60.0).abs() < 1e-6, "{}", tr.inner_incidence_rad.to_degrees());
    assert!(tr.transmittance() > 0.8 && tr.transmittance() < 0.85, "T = {}", tr.transmittance());
    // Reciprocity: from far outside back along the exit ray.
    let far = tr.outer_hit_m + 10.0 * tr.exit_direction;
    let back = -tr.exit_direction;
    let (t_out, n_out) = Surface::Sphere { center_m, radius_m: 4.0 + shield.thickness_m }.intersect(far, back).unwrap();
    let p2 = far + t_out * back;
    assert!((p2 - tr.outer_hit_m).length() < 1e-10);
    let Interface::Refracted { direction: inside, .. } = refract(back, n_out, air.index(587.6e-9), tr.indices.0) else {
        panic!()
    };
    assert!((inside + tr.inside_direction).length() < 1e-10, "reversible inside the glass");
    // Backwards, sideways beyond the glass, grazing: reported.
    assert_eq!(shield.trace(-DVec3::Z, 550e-9, &air).unwrap(), Err(Blocked::Missed));
    assert_eq!(shield.trace(DVec3::X, 550e-9, &air).unwrap(), Err(Blocked::Missed));
    let flat = Windshield::flat_raked();
    assert_eq!(flat.trace(DVec3::new(0.0, -1.0, -0.2), 550e-9, &air).unwrap(), Err(Blocked::Missed));
    // A concentric shell cannot trap light (like a slab), so force the
    // path: a "glass" of index 1 below the air's at 89.95° incidence.
    let plate = Windshield { glass: GlassIndex::Constant(1.0), half_extent_m: 1e5, ..Windshield::flat_raked() };
    let Surface::Plane { normal, .. } = plate.inner else { panic!() };
    let grazing = (normal * 0.0008727 + normal.cross(DVec3::X).normalize()).normalize();
    let hit = plate.trace(grazing, 550e-9, &air).unwrap();
    assert_eq!(hit, Err(Blocked::TotalInternalReflection), "grazing into a lower index must report TIR");
    assert!(shield.trace(DVec3::ZERO, 550e-9, &air).is_err(), "zero direction is an error");
    assert!(shield.trace(DVec3::Z, -1.0, &air).is_err());
}

/// Glass and air indices against published values. Soda-lime (Rubin 1985)
/// at 587.6 nm: 1.5234 (±2e-4 from the formula's own rounding). Standard
/// air (Ciddor 1996) at 633 nm: n − 1 = 2.7653e-4; at 20 °C, 101 325 Pa,
/// dry: 2.7180e-4, the value commonly tabulated for a HeNe laser in
/// laboratory air (±5e-8). Humidity lowers n; heat lowers n; normal
/// dispersion.
#[test]
fn glass_and_air_indices() {
    assert!((soda_lime_glass(587.6e-9) - 1.5234).abs() < 2e-4);
    assert!(soda_lime_glass(450e-9) > soda_lime_glass(650e-9));
    let std = Air::STANDARD;
    assert!((std.index(632.99e-9) - 1.0 - 2.7653e-4).abs() < 5e-8, "{}", std.index(632.99e-9) - 1.0);
    let lab = Air { temperature_c: 20.0, ..Air::STANDARD };
    assert!((lab.index(632.99e-9) - 1.0 - 2.7180e-4).abs() < 5e-8, "{}", lab.index(632.99e-9) - 1.0);
    let humid = Air { water_vapour_pa: 1000.0, ..lab };
    assert!(humid.index(633e-9) < lab.index(633e-9));
    let hot = Air { temperature_c: 40.0, ..Air::STANDARD };
    assert!(hot.index(633e-9) < std.index(633e-9));
    assert!(std.index(450e-9) > std.index(650e-9));
    let e = Air { pressure_pa: 0.0, ..Air::STANDARD }.validate().unwrap_err().to_string();
    assert!(e.contains("pressure_pa"), "{e}");
}

fn second_moments(i: &[f64], n: usize, axis: (f64, f64)) -> (f64, f64) {
    let c = (n / 2) as f64;
    let (ca, sa) = axis;
    let (mut maa, mut mbb, mut tot) = (0.0, 0.0, 0.0);
    for (k, v) in i.iter().enumerate() {
        let (y, x) = ((k / n) as f64 - c, (k % n) as f64 - c);
        let (a, b) = (x * ca + y * sa, -x * sa + y * ca);
        maa += v * a * a;
        mbb += v * b * b;
        tot += v;
    }
    (maa / tot, mbb / tot)
}

/// Normal incidence is the flat model bit for bit; at 60° the PSF is
/// stretched by 1/cos 60° = 2 along the plane of incidence (second
/// moments, within 2 %: bilinear resampling of the aperture) and unchanged
/// across it (within 1 %), for a plane of incidence at 30° to the grid.
#[test]
fn tilt_stretches_the_psf_along_the_plane_of_incidence() {
    let (n, pitch) = (256, 10e-6);
    let c = (n / 2) as f64;
    let amp: Vec<f64> = (0..n * n)
        .map(|i| {
            let (y, x) = ((i / n) as f64 - c, (i % n) as f64 - c);
            (-(x * x + y * y) / (2.0 * 24.0f64.powi(2))).exp()
        })
        .collect();
    let mask = Field::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap();
    let prop = Propagation::try_new(550e-9, 1.0).unwrap();
    let mut p = Propagator::<f64>::new(n).unwrap();
    let flat = p.psf(&mask, prop, Method::Fraunhofer).unwrap();
    let same = oblique_psf(&mut p, &mask, ObliqueView::NORMAL, prop, Method::Fraunhofer).unwrap();
    assert!(same == flat, "normal incidence must equal the flat model");
    let az = 30f64.to_radians();
    let view = ObliqueView { incidence_rad: 60f64.to_radians(), azimuth_rad: az };
    let tilted = oblique_psf(&mut p, &mask, view, prop, Method::Fraunhofer).unwrap();
    let axis = (az.cos(), az.sin());
    let (a0, b0) = second_moments(&flat.intensity, n, axis);
    let (a1, b1) = second_moments(&tilted.intensity, n, axis);
    let stretch = (a1 / a0).sqrt();
    assert!((stretch - 2.0).abs() < 0.04, "stretch along the plane of incidence {stretch}");
    assert!(((b1 / b0).sqrt() - 1.0).abs() < 0.01, "across: {}", (b1 / b0).sqrt());
    assert!(foreshorten(&mask, ObliqueView { incidence_rad: 1.6, azimuth_rad: 0.0 }).is_err());
}

/// Spiral points on a cap are even: nearest-neighbour distances vary by a
/// coefficient of variation < 0.1 (random points: ~0.5), and every sub-cap
/// holds points in proportion to its area (±10 %).
#[test]
fn spiral_points_are_even() {
    let half = 30f64.to_radians();
    let pts = spiral_cap(600, half);
    assert_eq!(pts.len(), 600);
    assert!(pts.iter().all(|p| (p.length() - 1.0).abs() < 1e-12 && p.z >= half.cos() - 1e-12));
    let nn: Vec<f64> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            pts.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, q)| (*p - *q).length()).fold(f64::MAX, f64::min)
        })
        .collect();
    let interior: Vec<f64> = nn.iter().zip(&pts).filter(|(_, p)| p.z > (0.8 * half).cos()).map(|(d, _)| *d).collect();
    let mean = interior.iter().sum::<f64>() / interior.len() as f64;
    let cv = (interior.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / interior.len() as f64).sqrt() / mean;
    assert!(cv < 0.1, "nearest-neighbour CV {cv}");
    let inner = 15f64.to_radians();
    let frac = pts.iter().filter(|p| p.z >= inner.cos()).count() as f64 / pts.len() as f64;
    let want = (1.0 - inner.cos()) / (1.0 - half.cos());
    assert!((frac / want - 1.0).abs() < 0.1, "sub-cap fraction {frac} vs {want}");
    let grid = uniform_plane(4, 1.0, 10.0);
    assert_eq!(grid.len(), 16);
    assert!((grid[1].x - grid[0].x - 0.5).abs() < 1e-12 && grid.iter().all(|p| p.z == 10.0));
}
