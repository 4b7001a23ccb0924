//! Times one default multi-scale PSF against the single-window PSF it replaces (one thread, medians of 15).
use std::time::Instant;
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::{Field, Grid, HELIUM_D_M, Method, Propagation, Propagator, masks, wiper::WiperSystem};
fn median(mut v: Vec<f64>) -> f64 { v.sort_by(|a, b| a.partial_cmp(b).unwrap()); v[v.len() / 2] }
fn main() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let g = WiperSystem::night_after_rain(0x5EED);
        let c = g.default_patch_center_m();
        let reps = std::env::var("REPS").map(|v| v.parse().unwrap()).unwrap_or(15);
        for (core_n, line_rows) in [(128usize, 16usize), (128, 24), (256, 24)] {
            let ms = MultiScale { core_n, line_rows, ..MultiScale::DEFAULT };
            let t: Vec<f64> = (0..reps).map(|_| { let t = Instant::now(); multiscale_psf(&g, c, &ms).unwrap(); t.elapsed().as_secs_f64() }).collect();
            println!("multiscale core {core_n} rows {line_rows}: {:.2} ms", median(t) * 1e3);
        }
        let t: Vec<f64> = (0..reps).map(|_| {
            let t = Instant::now();
            let n = 256;
            let a = g.micro_patch_amplitude(c, 6e-3, n);
            let p = masks::disc(n, n as f64, 2);
            let f = Field::<f32>::try_from_amplitude(Grid::try_new(n, 6e-3 / n as f64).unwrap(), &a.iter().zip(&p).map(|(a, p)| (a * p) as f32).collect::<Vec<_>>()).unwrap();
            Propagator::<f32>::new(n).unwrap().psf(&f, Propagation::try_new(HELIUM_D_M, 0.7).unwrap(), Method::Fraunhofer).unwrap();
            t.elapsed().as_secs_f64()
        }).collect();
        println!("single window 256: {:.2} ms", median(t) * 1e3);
    });
}
