//! The CPU's share of a multi-scale PSF computed on the GPU (a benchmark,
//! not a test): `GpuMultiScale::run` for the plugin's default glare (a
//! 128² level 0, 16 streak rows of 4608 samples, a 256² grid out to 6.4°),
//! monochrome and in colour (8 wavelengths), repeated, with the thread CPU
//! time and the wall time of the call itself (encoding, uniforms,
//! submissions), then the wait for the GPU apart. On a discrete GPU the
//! submissions return at once and the call's CPU time is the bookkeeping
//! a source costs the frame; on lavapipe, which may run a submission's
//! shaders on the submitting thread, it is an upper bound on it.
//!
//! The batch rows record 16 such PSFs at 16 glass points as one
//! `GpuMultiScale::encode_batch` (what the plugin does with a frame's
//! sources), one encoder and one submission, and give the CPU time per PSF.
//!
//! `cargo bench --bench gpu_multiscale` (any Vulkan
//! adapter). Options: `RUNS=N` (default 40).

use bevy_windshield_diffraction::gpu::{GpuKernels, GpuMultiScale, GpuResidue, GpuWork, MsItem, ParamStage, Seen};
use bevy_windshield_diffraction::windshield_optics::cpu_clock::CpuSpan;
use bevy_windshield_diffraction::windshield_optics::glass::oblique::ObliqueView;
use bevy_windshield_diffraction::windshield_optics::multiscale::MultiScale;
use bevy_windshield_diffraction::windshield_optics::spectral::{Band, SourceSpectrum, xyz_weights};
use bevy_windshield_diffraction::windshield_optics::wiper::WiperSystem;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

fn main() {
    let (device, queue, info) = match bevy_windshield_diffraction::test_utils::vulkan_device() {
        Ok(d) => d,
        Err(e) => {
            eprintln!("no Vulkan adapter: nothing to measure ({e})");
            return;
        }
    };
    let runs: usize = std::env::var("RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(40);
    let kernels = GpuKernels::new(&device);
    let wipers = WiperSystem::night_after_rain(0x5EED);
    let center = wipers.default_patch_center_m();
    let ms = MultiScale { reach_rad: 6.4f64.to_radians(), out_n: 256, ..MultiScale::DEFAULT };
    let band = Band::try_new(380e-9, 780e-9, 8).expect("a valid band");
    let weights = xyz_weights(&band, &SourceSpectrum::IlluminantA);
    let colour_ms = MultiScale { wavelength_m: band.start_m(), ..ms };
    let view = ObliqueView { incidence_rad: 1.0, azimuth_rad: 0.3 };
    println!("adapter: {} ({:?}), {runs} runs each after two unmeasured", info.name, info.device_type);
    println!();
    println!(
        "| PSF | call: thread CPU ms (median) | call: wall ms (median) | wait for the GPU: wall ms (median) | dispatches | bytes up |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, ms, colour) in [("monochrome", ms, None), ("colour, 8 wavelengths", colour_ms, Some(&weights[..]))] {
        let mut gpu = GpuMultiScale::new(&kernels);
        let mut residue = GpuResidue::new(&kernels);
        let seen = Seen { view, colour, eye: None };
        let (mut cpu, mut wall, mut wait) = (Vec::new(), Vec::new(), Vec::new());
        let mut work = Default::default();
        for i in 0..runs + 2 {
            let (span, start) = (CpuSpan::start(), Instant::now());
            work = gpu.run(&queue, &mut residue, &wipers, center, &ms, &seen).expect("runs on the GPU");
            let (c, w) = (span.elapsed_s(), start.elapsed().as_secs_f64());
            let start = Instant::now();
            let _ = device.poll(wgpu::PollType::wait_indefinitely());
            if i >= 2 {
                (cpu.push(c), wall.push(w), wait.push(start.elapsed().as_secs_f64()));
            }
        }
        let work: bevy_windshield_diffraction::gpu::GpuWork = work;
        println!(
            "| {name} | {:.3} | {:.3} | {:.3} | {} | {} |",
            1e3 * median(cpu),
            1e3 * median(wall),
            1e3 * median(wait),
            work.dispatches,
            work.upload_bytes
        );
    }
    const BATCH: usize = 16;
    let centers: Vec<[f64; 2]> =
        (0..BATCH).map(|i| [center[0] + 0.012 * i as f64 - 0.09, center[1] + 0.005 * (i % 4) as f64]).collect();
    for (name, ms, colour) in [("monochrome", ms, None), ("colour, 8 wavelengths", colour_ms, Some(&weights[..]))] {
        let mut gpu = GpuMultiScale::new(&kernels);
        let mut residue = GpuResidue::new(&kernels);
        let mut stage = ParamStage::new(&kernels);
        let seen = Seen { view, colour, eye: None };
        let items: Vec<MsItem> =
            centers.iter().map(|&c| MsItem { wipers: &wipers, center_m: c, ms: &ms, seen }).collect();
        let (mut cpu, mut wall, mut wait) = (Vec::new(), Vec::new(), Vec::new());
        let mut work = GpuWork::default();
        for i in 0..runs + 2 {
            let (span, start) = (CpuSpan::start(), Instant::now());
            let mut encoder = device.create_command_encoder(&Default::default());
            let works = gpu.encode_batch(&queue, &mut stage, &mut encoder, &mut residue, &items, |_, _, _| Ok(()));
            stage.submit(&queue, [encoder.finish()]);
            let (c, w) = (span.elapsed_s(), start.elapsed().as_secs_f64());
            work = GpuWork::default();
            for w in works {
                work += w.expect("runs on the GPU");
            }
            let start = Instant::now();
            let _ = device.poll(wgpu::PollType::wait_indefinitely());
            if i >= 2 {
                (
                    cpu.push(c / BATCH as f64),
                    wall.push(w / BATCH as f64),
                    wait.push(start.elapsed().as_secs_f64() / BATCH as f64),
                );
            }
        }
        println!(
            "| {name}, a batch of {BATCH}, per PSF | {:.3} | {:.3} | {:.3} | {:.1} | {} |",
            1e3 * median(cpu),
            1e3 * median(wall),
            1e3 * median(wait),
            work.dispatches as f64 / BATCH as f64,
            work.upload_bytes / BATCH as u64
        );
    }
}
