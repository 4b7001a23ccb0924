use std::time::Instant;
use windshield_optics::{wiper::WiperSystem, Field, Grid, Method, Propagation, Propagator, masks, HELIUM_D_M};
fn main() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let g0 = WiperSystem::night_after_rain(0x5EED);
        for rows in [8usize] { let ms = windshield_optics::multiscale::MultiScale { observer_distance_m: 0.0, line_rows: rows, ..windshield_optics::multiscale::MultiScale::DEFAULT }; let mut v = vec![]; for _ in 0..15 { let t = Instant::now(); let _ = windshield_optics::multiscale::multiscale_psf(&g0, g0.default_patch_center_m(), &ms).unwrap(); v.push(t.elapsed().as_secs_f64()); } v.sort_by(|a, b| a.partial_cmp(b).unwrap()); println!("multiscale rows {rows}: {:.2} ms", v[7] * 1e3); }
        let dirs = g0.streak_directions(g0.default_patch_center_m()); let grid = windshield_optics::wiper::patch::SampleGrid { center: g0.default_patch_center_m(), along: dirs[0], pitch_along_m: 1.68e-6, n_along: 3572, pitch_across_m: 6e-3 / 8.0, rows: 8 }; let t = Instant::now(); for _ in 0..10 { let _ = g0.sample_grid_amplitude(&grid, Default::default()); } println!("rows sampling {:.2} ms", t.elapsed().as_secs_f64() * 100.0);
        let g = WiperSystem::night_after_rain(0x5EED);
        let c = g.default_patch_center_m();
        for n in [64usize, 128, 256, 512] {
            let mut ts = vec![];
            let mut tf = vec![];
            for _ in 0..9 {
                let t = Instant::now();
                let a = g.micro_patch_amplitude(c, 6e-3 * n as f64 / 256.0 * 0.25, n);
                ts.push(t.elapsed().as_secs_f64());
                let f = Field::<f32>::try_from_amplitude(Grid::try_new(n, 1e-5).unwrap(), &a.iter().map(|v| *v as f32).collect::<Vec<_>>()).unwrap();
                let mut p = Propagator::<f32>::new(n).unwrap();
                let t = Instant::now();
                let _ = p.psf(&f, Propagation::try_new(HELIUM_D_M, 0.7).unwrap(), Method::Fraunhofer).unwrap();
                tf.push(t.elapsed().as_secs_f64());
            }
            ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
            tf.sort_by(|a, b| a.partial_cmp(b).unwrap());
            println!("n={n} sample {:.3} ms fft-psf {:.3} ms", ts[4] * 1e3, tf[4] * 1e3);
        }
        let _ = masks::disc(4, 4.0, 2);
    });
}
#[allow(dead_code)]
fn unused() {}
