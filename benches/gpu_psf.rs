//! GPU PSF timings (a benchmark, not a test): for N = 64 … 2048,
//! the GPU's time per pass from timestamp queries where the adapter has
//! them, the wall time of a whole PSF (upload, passes, readback), and the
//! GPU's error against the f64 CPU PSF; and 16 sources at 512² one after
//! another and as one batch (the product's goal for 16 sources × 8
//! wavelengths is 0.5 ms on a discrete GPU). The CPU's times for the same PSFs are the
//! optics crate's criterion benchmark (`cargo bench -p windshield_optics
//! --bench psf`): measured here they would be the unoptimised instances of
//! its generics (see the root Cargo.toml).
//!
//! Then the masks made on the GPU (`GpuResidue`: the micro patch from the
//! wiper state, the pupil, the foreshortening), N = 256 … 2048: the GPU's
//! time per pass, the wall time of a mask (its submission and the wait,
//! nothing read back), and the CPU's patch × pupil, foreshortened, for the
//! same mask in the same run.
//!
//! `cargo bench --bench gpu_psf` (any Vulkan adapter; lavapipe runs it on
//! the CPU, where only the split across passes means something).

use bevy_windshield_diffraction::gpu::{GpuKernels, GpuPsf, GpuResidue, MaskTimes, ParamStage, PassTimes};
use bevy_windshield_diffraction::windshield_optics::{Field, Grid, Method, Propagation, Propagator, masks};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let sizes = [64usize, 128, 256, 512, 1024, 2048];
    let (device, queue, info) = match bevy_windshield_diffraction::test_utils::vulkan_device() {
        Ok(d) => d,
        Err(e) => {
            eprintln!("no Vulkan adapter: nothing to measure ({e})");
            return;
        }
    };
    let kernels = GpuKernels::new(&device);
    let timestamps = device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
    println!("adapter: {} ({:?}), timestamps: {timestamps}", info.name, info.device_type);
    println!();
    println!(
        "| N | GPU chirp ms | GPU rows ms | GPU columns ms | GPU intensity ms | GPU PSF wall ms | GPU rel-L2 vs f64 |"
    );
    println!("|---|---|---|---|---|---|---|");
    let (lambda, d) = (587.5618e-9, 0.7);
    for &n in &sizes {
        let (amp, pitch) = masks::default_patch(n);
        let mask = Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap();
        let input: Vec<[f32; 2]> = mask.data().iter().map(|z| [z.re as f32, z.im as f32]).collect();
        let mut gpu = GpuPsf::new(&kernels, n).unwrap();
        let timed = gpu.enable_timestamps(&queue);
        let runs = if n <= 256 { 30 } else { 10 };
        let (mut wall, mut passes) = (Vec::new(), Vec::<PassTimes>::new());
        let mut got = Vec::new();
        for _ in 0..runs + 2 {
            let t = Instant::now();
            got = gpu.psf_blocking(&queue, &input, pitch, lambda, d, false).unwrap();
            wall.push(t.elapsed().as_secs_f64());
            passes.extend(gpu.last_pass_times());
        }
        let prop = Propagation::try_new(lambda, d).unwrap();
        let want = Propagator::<f64>::new(n).unwrap().psf(&mask, prop, Method::Fraunhofer).unwrap();
        let num: f64 = got.iter().zip(&want.intensity).map(|(g, w)| (*g as f64 - w).powi(2)).sum();
        let den: f64 = want.intensity.iter().map(|w| w * w).sum();
        let ms = |v: Vec<f64>| format!("{:.3}", 1e3 * median(v));
        let pass = |f: fn(&PassTimes) -> f64| {
            if timed { ms(passes.iter().skip(2).map(f).collect()) } else { "-".into() }
        };
        println!(
            "| {n} | {} | {} | {} | {} | {} | {:.1e} |",
            pass(|p| p.chirp_s),
            pass(|p| p.rows_s),
            pass(|p| p.columns_s),
            pass(|p| p.intensity_s),
            ms(wall[2..].to_vec()),
            (num / den).sqrt()
        );
    }
    let n = 512;
    let (amp, pitch) = masks::default_patch(n);
    let input: Vec<[f32; 2]> = amp.iter().map(|a| [*a as f32, 0.0]).collect();
    let gpu = GpuPsf::new(&kernels, n).unwrap();
    let mut batch = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        for _ in 0..16 {
            gpu.psf_blocking(&queue, &input, pitch, lambda, d, false).unwrap();
        }
        batch.push(t.elapsed().as_secs_f64());
    }
    println!();
    println!("16 sources x 512^2, one after another (wall, median of 5): {:.1} ms", 1e3 * median(batch));
    // The same 16 as one batch: one dispatch per pass for all.
    let mut batched = GpuPsf::new_batched(&kernels, n, 16).unwrap();
    batched.enable_timestamps(&queue);
    let masks: Vec<&[[f32; 2]]> = (0..16).map(|_| input.as_slice()).collect();
    let (mut wall, mut gpu_s) = (Vec::new(), Vec::new());
    for _ in 0..5 {
        let t = Instant::now();
        batched.psf_batch_blocking(&queue, &masks, pitch, lambda, d, false).unwrap();
        wall.push(t.elapsed().as_secs_f64());
        gpu_s.extend(batched.last_pass_times().map(|p| p.total_s()));
    }
    let gpu_ms = if gpu_s.is_empty() { "-".to_string() } else { format!("{:.1}", 1e3 * median(gpu_s)) };
    println!("16 sources x 512^2, one batch (wall, median of 5): {:.1} ms; GPU passes {gpu_ms} ms", 1e3 * median(wall));
    masks_on_the_gpu(&kernels, &queue);
}

/// The masks made on the GPU against the CPU's, per N (see the module docs).
fn masks_on_the_gpu(kernels: &GpuKernels, queue: &wgpu::Queue) {
    use bevy_windshield_diffraction::windshield_optics::glass::oblique::{ObliqueView, foreshorten};
    use bevy_windshield_diffraction::windshield_optics::wiper::WiperSystem;
    let wipers = WiperSystem::night_after_rain(7);
    let center = wipers.default_patch_center_m();
    let view = ObliqueView { incidence_rad: 60f64.to_radians(), azimuth_rad: 0.3 };
    let pupil_m = 6e-3;
    let mut residue = GpuResidue::new(kernels);
    let timed = residue.enable_timestamps(queue);
    residue.sync(queue, &wipers).unwrap();
    println!();
    println!("Masks (6 mm pupil, 60° incidence, driver's wiper), median of 10:");
    println!("| N | GPU tables ms | GPU samples ms | GPU pupil ms | GPU mask wall ms | CPU mask ms |");
    println!("|---|---|---|---|---|---|");
    for n in [256usize, 512, 1024, 2048] {
        let plan = GpuPsf::new(kernels, n).unwrap();
        let layout = wipers.micro_patch_layout(center, pupil_m, n).unwrap();
        let (mut wall, mut times, mut cpu) = (Vec::new(), Vec::<MaskTimes>::new(), Vec::new());
        for _ in 0..12 {
            let t = Instant::now();
            let mut encoder = kernels.device().create_command_encoder(&Default::default());
            let mut stage = ParamStage::new(kernels);
            residue.encode(&mut stage, &mut encoder, &layout, None, 550e-9).unwrap();
            residue.encode_pupil_mask(&mut stage, &mut encoder, n, view, plan.mask_buffer(), 0).unwrap();
            residue.resolve_timestamps(&mut encoder);
            stage.submit(queue, [encoder.finish()]);
            kernels.device().poll(wgpu::PollType::wait_indefinitely()).unwrap();
            wall.push(t.elapsed().as_secs_f64());
            times.extend(residue.read_times_blocking().unwrap());
            let t = Instant::now();
            let patch = wipers.micro_patch(center, pupil_m, n, None, 550e-9).unwrap();
            let pupil = masks::disc(n, n as f64, 2);
            let data = patch.data().iter().zip(&pupil).map(|(t, p)| t * *p).collect();
            let mask = Field::try_new(Grid::try_new(n, pupil_m / n as f64).unwrap(), data).unwrap();
            std::hint::black_box(foreshorten(&mask, view).unwrap().cast::<f32>());
            cpu.push(t.elapsed().as_secs_f64());
        }
        let ms = |v: Vec<f64>| format!("{:.3}", 1e3 * median(v));
        let pass = |f: fn(&MaskTimes) -> f64| {
            if timed { ms(times.iter().skip(2).map(f).collect()) } else { "-".into() }
        };
        println!(
            "| {n} | {} | {} | {} | {} | {} |",
            pass(|t| t.tables_s),
            pass(|t| t.samples_s),
            pass(|t| t.pupil_s),
            ms(wall[2..].to_vec()),
            ms(cpu[2..].to_vec())
        );
    }
}
