//! Probe: multi-scale PSF of the built-in patch against a point-sampled fine reference.
use std::time::Instant;
use windshield_optics::fft2::Fft2;
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::wiper::{WiperSystem, patch::PatchSampling};
use windshield_optics::{Complex, HELIUM_D_M, masks};

fn bins() -> Vec<f64> { let mut v = vec![]; let mut a = 0.2f64; while a < 12.0 { v.push(a); a *= 2f64.sqrt(); } v }

/// Azimuthal mean density in bins [b_i, b_{i+1}) degrees, and energy.
fn azimuthal(n: usize, pitch: f64, f: impl Fn(usize) -> f64, natural: bool, edges: &[f64]) -> Vec<f64> {
    let mut s = vec![0.0; edges.len()];
    let mut c = vec![0.0; edges.len()];
    for k in 0..n * n {
        let (y, x) = if natural {
            let sg = |i: usize| if i < n / 2 { i as f64 } else { i as f64 - n as f64 };
            (sg(k / n), sg(k % n))
        } else { ((k / n) as f64 - (n / 2) as f64, (k % n) as f64 - (n / 2) as f64) };
        let t = (y.hypot(x) * pitch).to_degrees();
        for b in 0..edges.len() - 1 {
            if t >= edges[b] && t < edges[b + 1] { s[b] += f(k); c[b] += 1.0; }
        }
    }
    s.iter().zip(&c).map(|(a, b)| if *b > 0.0 { a / b } else { 0.0 }).collect()
}

fn main() {
    let g = WiperSystem::night_after_rain(0x5EED);
    let c = g.default_patch_center_m();
    let edges = bins();
    let n = 4096;
    let t0 = Instant::now();
    let t = g.micro_patch_sampled(c, 6e-3, n, None, HELIUM_D_M, PatchSampling::Point).unwrap();
    let pupil = masks::disc(n, n as f64, 2);
    let area: f64 = pupil.iter().map(|p| p * p).sum();
    let area_lin: f64 = pupil.iter().sum(); let _ = area_lin;
    let mean = t.data().iter().zip(&pupil).map(|(t, p)| t * *p * *p).sum::<Complex<f64>>() / area;
    let sub = if std::env::var("WS_NO_AIRY").is_ok() { mean } else { Complex::new(0.0, 0.0) };
    let mut buf: Vec<Complex<f64>> = t.data().iter().zip(&pupil).map(|(t, p)| (t - sub) * *p).collect();
    Fft2::<f64>::new(n).forward(&mut buf);
    let pitch = HELIUM_D_M / 6e-3;
    let norm = 1.0 / ((n * n) as f64 * area * pitch * pitch);
    let dens: Vec<f64> = buf.iter().map(|z| z.norm_sqr() * norm).collect();
    eprintln!("reference {:.1} s", t0.elapsed().as_secs_f64());
    let sg = |i: usize| if i < n / 2 { i as f64 } else { i as f64 - n as f64 };
    let dirs = g.streak_directions(c);
    println!("directions {dirs:?}");
    {
        let e = dirs[0];
        let (mut inb, mut outb) = ([0.0f64; 4], [0.0f64; 4]);
        let lim = [0.2f64, 0.4, 0.8, 1.6, 3.2];
        for k in 0..n * n {
            let (my, mx) = (sg(k / n), sg(k % n));
            let (u, v) = (mx * pitch, -my * pitch);
            let th = u.hypot(v).to_degrees();
            let tt = (-u * e[1] + v * e[0]).abs().to_degrees();
            for b in 0..4 { if th >= lim[b] && th < lim[b + 1] { if tt < 0.05 { inb[b] += dens[k]; } else { outb[b] += dens[k]; } } }
        }
        for b in 0..4 { println!("{}-{}°: off-streak (>0.05° lateral) share {:.3}", lim[b], lim[b + 1], outb[b] / (inb[b] + outb[b])); }
    }
    let reference = azimuthal(n, pitch, |k| dens[k], true, &edges);
    // energy beyond radii
    let mut radial: Vec<(f64, f64)> = (0..n * n).map(|k| ((sg(k / n).hypot(sg(k % n)) * pitch).to_degrees(), dens[k] * pitch * pitch)).collect();
    radial.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
    let total: f64 = radial.iter().map(|r| r.1).sum();
    let scattered: f64 = radial.iter().filter(|r| r.0 > 0.1).map(|r| r.1).sum();
    let mut acc = 0.0;
    for r in &radial { if r.0 > 0.1 { acc += r.1; for q in [0.9, 0.95, 0.99, 0.995, 0.999] { if acc - r.1 < q * scattered && acc >= q * scattered { println!("{:.1}% of scattered (>0.1°) within {:.2}°", q * 100.0, r.0); } } } }
    println!("total {total:.5} beyond 0.1°: {scattered:.5}; beyond 0.2° {:.5}", radial.iter().filter(|r| r.0 > 0.2).map(|r| r.1).sum::<f64>());
    let configs: Vec<(String, MultiScale)> = std::env::args().nth(1).map(|_| vec![]).unwrap_or_else(|| {
        let mut v = vec![];
        for (sub_n, k, ratio) in [(64, 16, 2.0)] { for (rows, core_n, d) in [(8usize, 256usize, 0.0f64), (8, 256, 0.7), (4, 256, 0.7)] {
            v.push((format!("rows {rows} core {core_n} d {d}"), MultiScale { observer_distance_m: d, sub_n, sub_patches: k, level_ratio: ratio, line_rows: rows, core_n, out_n: std::env::var("OUT_N").map(|v| v.parse().unwrap()).unwrap_or(256), ..MultiScale::DEFAULT })); }
        }
        v
    });
    print!("{:>7}", "deg"); for e in &edges[..edges.len() - 1] { print!("{:>8.2}", e); } println!();
    print!("{:>7}", "ref"); for r in &reference[..edges.len() - 1] { print!("{:>8.4}", r); } println!();
    for (name, ms) in configs {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let t0 = Instant::now();
        let got = pool.install(|| multiscale_psf(&g, c, &ms)).unwrap();
        let dt = t0.elapsed().as_secs_f64();
        let a = azimuthal(got.n, got.angular_pitch_rad, |k| got.psf_sr[k], false, &edges);
        // The reference drawn on the same grid: its energy splatted bilinearly.
        let on = got.n; let op = got.angular_pitch_rad; let oc = (on / 2) as f64;
        let mut drawn = vec![0.0f64; on * on];
        for k in 0..n * n {
            let (my, mx) = (sg(k / n), sg(k % n));
            if my.abs() <= 2.0 && mx.abs() <= 2.0 { continue; }
            let (fy, fx) = (my * pitch / op + oc, mx * pitch / op + oc);
            let (y0, x0) = (fy.floor(), fx.floor()); let (wy, wx) = (fy - y0, fx - x0);
            for (dy, wy) in [(0isize, 1.0 - wy), (1, wy)] { for (dx, wx) in [(0isize, 1.0 - wx), (1, wx)] {
                let (y, x) = (y0 as isize + dy, x0 as isize + dx);
                if y >= 0 && x >= 0 && (y as usize) < on && (x as usize) < on { drawn[y as usize * on + x as usize] += dens[k] * pitch * pitch / (op * op) * wy * wx; }
            } }
        }
        let reference = azimuthal(on, op, |k| drawn[k], false, &edges);
        print!("{:>7}", "err%");
        let reach = ms.reach_rad.to_degrees();
        for (i, (x, r)) in a.iter().zip(&reference).enumerate().take(edges.len() - 1) { if edges[i + 1] <= reach { print!("{:>8.1}", 100.0 * (x / r - 1.0)); } }
        let e_ref: f64 = radial.iter().filter(|r| r.0 > 0.2 && r.0 <= reach).map(|r| r.1).sum();
        let mut e_got = 0.0; let p = got.angular_pitch_rad; let oc = (got.n / 2) as f64;
        for k in 0..got.n * got.n { let th = (((k / got.n) as f64 - oc).hypot((k % got.n) as f64 - oc) * p).to_degrees(); if th > 0.2 { e_got += got.psf_sr[k] * p * p; } }
        println!("  {name}: {:.2} ms, {} samples, energy(0.2°..reach) {:+.1}%, core {:.4} T {:.4}", dt * 1e3, got.samples, 100.0 * (e_got / e_ref - 1.0), got.core_fraction, got.transmitted_fraction);
    }
}
