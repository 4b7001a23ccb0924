//! Where the streak lies: lateral centroid and spread of the multi-scale glare across the streak direction, by radius.
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::wiper::WiperSystem;
fn main() {
    let g = WiperSystem::night_after_rain(0x5EED);
    let c = g.default_patch_center_m();
    let e = g.streak_directions(c)[0];
    println!("direction {e:?}, pivot distance {:.3} m", { let w = &g.wipers()[0]; ((c[0] - w.arm.pivot_m[0]).hypot(c[1] - w.arm.pivot_m[1])) });
    for rows in [16usize, 64] {
        let ms = MultiScale { line_rows: rows, ..MultiScale::DEFAULT };
        let got = multiscale_psf(&g, c, &ms).unwrap();
        let (n, p) = (got.n, got.angular_pitch_rad.to_degrees());
        let oc = (n / 2) as f64;
        print!("rows {rows}:");
        for r0 in [0.5f64, 1.0, 2.0, 3.0, 4.0, 4.8] {
            let (mut s, mut st, mut st2) = (0.0, 0.0, 0.0);
            for k in 0..n * n {
                let (ty, tx) = (((k / n) as f64 - oc) * p, ((k % n) as f64 - oc) * p);
                let (u, v) = (tx, -ty);
                let tr = u * e[0] + v * e[1];
                let tt = -u * e[1] + v * e[0];
                if (tr - r0).abs() < 0.1 { s += got.psf_sr[k]; st += got.psf_sr[k] * tt; st2 += got.psf_sr[k] * tt * tt; }
            }
            let m = st / s;
            print!("  {r0}°: {:+.3}±{:.3}", m, (st2 / s - m * m).sqrt());
        }
        println!();
    }
}
