//! The wiper model's per-frame costs: the incremental update of a 1024×512
//! texture with both wipers on high at 60 Hz, and a 512² micro patch.
//! Run: `cargo bench -p windshield_optics --bench wiper`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::time::Duration;
use windshield_optics::wiper::texture::ResidueTexture;
use windshield_optics::wiper::{WiperMode, WiperSystem};

fn wiper(c: &mut Criterion) {
    let mut system = WiperSystem::night_after_rain(1);
    system.set_mode(WiperMode::High).unwrap();
    let mut texture = ResidueTexture::try_new(&system, 1024, 512).unwrap();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut group = c.benchmark_group("wiper");
    group.sample_size(30).measurement_time(Duration::from_secs(3));
    group.bench_function("texture_frame_1024x512_high_60hz", |b| {
        b.iter(|| {
            let seg = system.advance(1.0 / 60.0);
            texture.apply(&system, &seg).len()
        })
    });
    let center = system.default_patch_center_m();
    group.bench_function("micro_patch_512_1thread", |b| {
        one.install(|| b.iter(|| system.micro_patch_amplitude(center, 6e-3, 512)))
    });
    group.bench_function("micro_patch_512_all_threads", |b| b.iter(|| system.micro_patch_amplitude(center, 6e-3, 512)));
    group.finish();
}

criterion_group!(benches, wiper);
criterion_main!(benches);
