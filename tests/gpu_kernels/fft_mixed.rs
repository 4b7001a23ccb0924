//! The mixed-radix line FFT (`fft_mixed.wgsl`) against rustfft (f64): rows
//! of the streak rows' lengths, a strided set of columns, and every radix
//! alone; rel-L2 ≤ 2e-6, the bound of the power-of-two GPU FFT.

use super::support::{device, read_buffer};
use bevy_windshield_diffraction::gpu::{GpuKernels, GpuLineFft, LineLayout};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

fn random(len: usize, seed: u64) -> Vec<Complex<f64>> {
    let mut r = bevy_windshield_diffraction::windshield_optics::rng::SplitMix64::new(seed);
    (0..len).map(|_| Complex::new(r.next_f64() - 0.5, r.next_f64() - 0.5)).collect()
}

/// Runs `layout` on `input` (the whole buffer) and returns the buffer the
/// result ends in.
fn run(kernels: &GpuKernels, queue: &wgpu::Queue, layout: LineLayout, input: &[Complex<f64>]) -> Vec<[f32; 2]> {
    use wgpu::BufferUsages as U;
    let device = kernels.device();
    let bytes = (input.len() * 8) as u64;
    let make = |label| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes,
            usage: U::STORAGE | U::COPY_DST | U::COPY_SRC,
            mapped_at_creation: false,
        })
    };
    let (a, b) = (make("test:first"), make("test:second"));
    let data: Vec<[f32; 2]> = input.iter().map(|z| [z.re as f32, z.im as f32]).collect();
    queue.write_buffer(&a, 0, bytemuck::cast_slice(&data));
    let plan = GpuLineFft::new(kernels, layout, &a, &b).expect("plans");
    let mut encoder = device.create_command_encoder(&Default::default());
    plan.encode(&mut encoder);
    queue.submit([encoder.finish()]);
    read_buffer(kernels, queue, if plan.ends_in_second() { &b } else { &a }, bytes)
}

/// rustfft's forward transform of every line of `layout` in `x`.
fn reference(layout: LineLayout, x: &[Complex<f64>]) -> Vec<Complex<f64>> {
    let fft = FftPlanner::<f64>::new().plan_fft_forward(layout.n);
    let mut out = x.to_vec();
    let mut line = vec![Complex::new(0.0, 0.0); layout.n];
    for batch in 0..layout.batches {
        for l in 0..layout.lines {
            let base = batch * layout.batch_stride + l * layout.line_stride;
            for (i, v) in line.iter_mut().enumerate() {
                *v = x[base + i * layout.elem_stride];
            }
            fft.process(&mut line);
            for (i, v) in line.iter().enumerate() {
                out[base + i * layout.elem_stride] = *v;
            }
        }
    }
    out
}

fn rel_l2(got: &[[f32; 2]], want: &[Complex<f64>]) -> f64 {
    let num: f64 = got.iter().zip(want).map(|(g, w)| (g[0] as f64 - w.re).powi(2) + (g[1] as f64 - w.im).powi(2)).sum();
    let den: f64 = want.iter().map(|w| w.norm_sqr()).sum();
    (num / den).sqrt()
}

#[test]
fn mixed_radix_lines_match_rustfft() {
    let Some((kernels, queue)) = device() else { return };
    let layouts = [
        // The default streak rows at 589 nm and 380 nm (16 rows each).
        LineLayout::rows(4608, 16),
        LineLayout::rows(7200, 16),
        // Their 16-point transforms across the rows: strided columns.
        LineLayout { n: 16, lines: 4608, line_stride: 1, elem_stride: 4608, batches: 1, batch_stride: 0 },
        // Two directions' blocks of 16 rows × 600, columns of each.
        LineLayout { n: 16, lines: 600, line_stride: 1, elem_stride: 600, batches: 2, batch_stride: 9600 },
        // Each radix alone, and a length with every radix.
        LineLayout::rows(2, 3),
        LineLayout::rows(3, 3),
        LineLayout::rows(4, 3),
        LineLayout::rows(5, 3),
        LineLayout::rows(600, 5),
        LineLayout::rows(3125, 2),
    ];
    for (i, layout) in layouts.into_iter().enumerate() {
        let len = (layout.batches - 1) * layout.batch_stride
            + (layout.lines - 1) * layout.line_stride
            + (layout.n - 1) * layout.elem_stride
            + 1;
        let x = random(len, 40 + i as u64);
        let got = run(&kernels, &queue, layout, &x);
        let want = reference(layout, &x);
        let e = rel_l2(&got, &want);
        println!("{layout:?}: rel-L2 {e:.2e}");
        assert!(e <= 2e-6, "{layout:?}: rel-L2 {e:e}");
        // A single bin's worst error, against the largest bin.
        let peak = want.iter().map(|w| w.norm()).fold(0.0, f64::max);
        let worst =
            got.iter().zip(&want).map(|(g, w)| (Complex::new(g[0] as f64, g[1] as f64) - w).norm()).fold(0.0, f64::max);
        assert!(
            worst <= 2e-6 * peak * (layout.n as f64).log2().max(1.0),
            "{layout:?}: worst bin {worst:e} of {peak:e}"
        );
    }
}

#[test]
fn lengths_the_plan_cannot_hold_are_refused_by_name() {
    let Some((kernels, _queue)) = device() else { return };
    let buffer = kernels.device().create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 8 * 4096,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let plan = |n, lines| GpuLineFft::new(&kernels, LineLayout::rows(n, lines), &buffer, &buffer);
    let err = plan(3566, 1).err().expect("a prime factor 1783");
    assert!(err.contains("n = 3566") && err.contains("2, 3 and 5"), "{err}");
    let err = plan(1000, 8).err().expect("8000 samples in a 4096-sample buffer");
    assert!(err.contains("first buffer"), "{err}");
    assert!(plan(1000, 0).is_err(), "no lines");
}
