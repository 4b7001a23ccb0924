use windshield_optics::{Complex, fft2::Fft2, masks, HELIUM_D_M};
fn main() {
    let n = 4096; let d = 6e-3;
    let pupil = masks::disc(n, n as f64, 2);
    let area: f64 = pupil.iter().map(|p| p * p).sum();
    let mut buf: Vec<Complex<f64>> = pupil.iter().map(|p| Complex::new(*p, 0.0)).collect();
    Fft2::<f64>::new(n).forward(&mut buf);
    let pitch = HELIUM_D_M / d;
    let norm = 1.0 / ((n * n) as f64 * area * pitch * pitch);
    let sg = |i: usize| if i < n / 2 { i as f64 } else { i as f64 - n as f64 };
    for th in [0.2f64, 0.5, 1.0, 2.0, 4.0] {
        let (lo, hi) = (th * 0.95, th * 1.05);
        let (mut s, mut c) = (0.0, 0.0);
        for k in 0..n * n { let t = (sg(k / n).hypot(sg(k % n)) * pitch).to_degrees(); if t >= lo && t < hi { s += buf[k].norm_sqr() * norm; c += 1.0; } }
        let x = std::f64::consts::PI * d * th.to_radians() / HELIUM_D_M;
        let analytic = std::f64::consts::PI * d * d / (4.0 * HELIUM_D_M * HELIUM_D_M) * 4.0 / (std::f64::consts::PI * x * x * x);
        println!("{th}°: sampled {:.4e} analytic {:.4e} ratio {:.3}", s / c, analytic, s / c / analytic);
    }
}
