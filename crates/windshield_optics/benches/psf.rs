//! In-memory PSF (mask → intensity) for N = 256…2048, f32 and f64, 1 and 2
//! threads: the numbers behind docs/SPEED.md. Run:
//! `cargo bench -p windshield_optics --bench psf`.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::time::Duration;
use windshield_optics::{Field, Grid, HELIUM_D_M, Method, Propagation, Propagator, Psf, Real, masks};

fn bench_one<T: Real>(c: &mut Criterion, n: usize, threads: usize) {
    let (amp, pitch) = masks::default_patch(n);
    let mask = Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap().cast::<T>();
    let prop = Propagation::try_new(HELIUM_D_M, 0.7).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let mut propagator = Propagator::<T>::new(n).unwrap();
    let mut out = Psf::empty(n);
    let mut group = c.benchmark_group(format!("fresnel_{}_{}t", T::NAME, threads));
    group.sample_size(10).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(2));
    group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
        pool.install(|| b.iter(|| propagator.psf_into(&mask, prop, Method::Fresnel, &mut out).unwrap()))
    });
    group.finish();
}

/// The FFT work alone: 2N length-N rustfft transforms over contiguous rows
/// (no chirp, no transpose, no |·|²), one thread: the floor under the PSF.
fn fft_floor(c: &mut Criterion) {
    use rustfft::{FftPlanner, num_complex::Complex};
    let n = 1024;
    let fft = FftPlanner::<f32>::new().plan_fft_forward(n);
    let mut buf = vec![Complex::new(0.5f32, 0.25); n * n];
    let mut scratch = vec![Complex::new(0.0f32, 0.0); fft.get_inplace_scratch_len()];
    let mut group = c.benchmark_group("rustfft_rows_only_f32_1t");
    group.sample_size(20).measurement_time(Duration::from_secs(2));
    group.bench_function(BenchmarkId::from_parameter(n), |b| {
        b.iter(|| {
            fft.process_with_scratch(&mut buf, &mut scratch);
            fft.process_with_scratch(&mut buf, &mut scratch);
        })
    });
    group.finish();
}

fn psf(c: &mut Criterion) {
    for n in [256, 512, 1024, 2048] {
        for threads in [1, 2] {
            bench_one::<f32>(c, n, threads);
            bench_one::<f64>(c, n, threads);
        }
    }
}

criterion_group!(benches, fft_floor, psf);
criterion_main!(benches);
