//! The two spectral strategies, time and accuracy: per-wavelength Fresnel
//! transforms against one transform rescaled per wavelength, for the
//! built-in patch (N = 256, 41 wavelengths over 380–780 nm, LED source).
//! The accuracy of each (rel-L2 of Y against per-wavelength) is printed
//! once before timing. Run: `cargo bench -p windshield_optics --bench spectral`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::time::Duration;
use windshield_optics::spectral::{Band, SourceSpectrum, SpectralMethod, spectral_psf};
use windshield_optics::{Field, Grid, Method, masks};

fn spectral(c: &mut Criterion) {
    let n = 256;
    let (amp, pitch) = masks::default_patch(n);
    let mask = Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap().cast::<f32>();
    let band = Band::try_new(380e-9, 780e-9, 41).unwrap();
    let src = SourceSpectrum::WhiteLed;
    let d = 0.7;
    for method in [Method::Fraunhofer, Method::Fresnel] {
        let exact = spectral_psf(&mask, d, &band, &src, method, SpectralMethod::PerWavelength).unwrap();
        let fast = spectral_psf(&mask, d, &band, &src, method, SpectralMethod::Rescale).unwrap();
        let num: f64 = exact.xyz.iter().zip(&fast.xyz).map(|(a, b)| (a[1] - b[1]).powi(2)).sum();
        let den: f64 = exact.xyz.iter().map(|a| a[1] * a[1]).sum();
        eprintln!("{}: rescale vs per-wavelength, rel-L2 of Y = {:.3e}", method.name(), (num / den).sqrt());
    }
    let mut group = c.benchmark_group("spectral_256_41wl");
    group.sample_size(10).measurement_time(Duration::from_secs(4));
    for (name, method, strategy) in [
        ("fraunhofer_per_wavelength", Method::Fraunhofer, SpectralMethod::PerWavelength),
        ("fraunhofer_rescale", Method::Fraunhofer, SpectralMethod::Rescale),
        ("fresnel_per_wavelength", Method::Fresnel, SpectralMethod::PerWavelength),
        ("fresnel_rescale", Method::Fresnel, SpectralMethod::Rescale),
    ] {
        group.bench_function(name, |b| b.iter(|| spectral_psf(&mask, d, &band, &src, method, strategy).unwrap()));
    }
    group.finish();
}

criterion_group!(benches, spectral);
criterion_main!(benches);
