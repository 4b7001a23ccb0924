//! Convolution-glare timings (a benchmark, not a test): for common view
//! sizes, the grid `plan_grid` picks, the GPU's time per stage from
//! timestamp queries where the adapter has them, and the wall time of a
//! whole frame's convolution (record, submit, wait). The kernel spectrum is
//! made once (it is cached while the PSF is unchanged) and not timed.
//!
//! `cargo bench --bench gpu_convolution` (any Vulkan adapter; lavapipe runs
//! it on the CPU, where only the split across stages means something).

use bevy_windshield_diffraction::MAX_GLARE_HDR_VALUE;
use bevy_windshield_diffraction::gpu::{ConvolutionParams, ConvolutionTimes, GlareConvolver, GpuKernels, plan_grid};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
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
    println!("Kernel reach 16 texels (the default 256² PSF, ±0.7°, at 1080p and a 45° field of view).");
    println!();
    println!(
        "| view | max N | grid N | texels a cell | bright ms | forward FFTs ms | multiply ms | inverse FFTs ms | composite ms | GPU total ms | wall ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (w, h) in [(320u32, 180u32), (640, 360), (1280, 720), (1920, 1080)] {
        for max_n in [1024usize, 2048] {
            let grid = plan_grid([w, h], 16.0 * h as f32 / 1080.0, max_n);
            let mut conv = GlareConvolver::new(&kernels, grid, wgpu::TextureFormat::Rgba16Float).unwrap();
            let timed = conv.enable_timestamps(&queue);
            let texture = device.create_texture(&wgpu::TextureDescriptor {
                label: Some("bench:hdr"),
                size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba16Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::RENDER_ATTACHMENT,
                view_formats: &[],
            });
            let view = texture.create_view(&Default::default());
            let n = grid.n;
            let mut kernel = [vec![[0.0f32; 2]; n * n], vec![[0.0f32; 2]; n * n]];
            for d in 1..16usize {
                kernel[0][d] = [1e-3, 1e-3];
                kernel[1][d] = [1e-3, 0.0];
            }
            let mut encoder = device.create_command_encoder(&Default::default());
            conv.set_kernel(&queue, &mut encoder, &kernel).unwrap();
            queue.submit([encoder.finish()]);
            conv.set_params(
                &queue,
                &ConvolutionParams { origin: [0, 0], view: [w, h], threshold: 0.0, max_value: MAX_GLARE_HDR_VALUE },
            );
            let runs = if n <= 512 { 20 } else { 6 };
            let (mut wall, mut stages) = (Vec::new(), Vec::<ConvolutionTimes>::new());
            // Two warm-up frames, then the timed ones.
            for run in 0..runs + 2 {
                let t = Instant::now();
                let mut encoder = device.create_command_encoder(&Default::default());
                conv.encode(&mut encoder, &view, &view);
                queue.submit([encoder.finish()]);
                device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
                let elapsed = t.elapsed().as_secs_f64();
                let times = conv.read_times_blocking().unwrap();
                if run >= 2 {
                    wall.push(elapsed);
                    stages.extend(times);
                }
            }
            let ms = |v: Vec<f64>| format!("{:.2}", 1e3 * median(v));
            let stage = |f: fn(&ConvolutionTimes) -> f64| {
                if timed { ms(stages.iter().map(f).collect()) } else { "-".into() }
            };
            println!(
                "| {w}×{h} | {max_n} | {n} | {} | {} | {} | {} | {} | {} | {} | {} |",
                grid.downsample,
                stage(|t| t.bright_s),
                stage(|t| t.forward_fft_s),
                stage(|t| t.multiply_s),
                stage(|t| t.inverse_fft_s),
                stage(|t| t.composite_s),
                stage(|t| t.total_s()),
                ms(wall)
            );
        }
    }
}
