//! Line FFTs of any length whose prime factors are 2, 3 and 5, on the GPU
//! (`fft_mixed.wgsl`): the multi-scale PSF's streak rows, whose lengths the
//! optics crate picks among those numbers (4608 = 2⁹·3², 7200 = 2⁵·3²·5²)
//! so that its CPU transforms run at rustfft's fast radices. A length is
//! split into radix-4 stages first, then 2, 3 and 5; each stage is one
//! dispatch over every line, ping-ponging between two buffers. Conventions
//! as rustfft's forward transform: `e^{−2πi kn/N}`, unnormalised, natural
//! order, `vec2<f32>` per sample.

use super::kernels::{GpuKernels, Kernel};
use super::params::MixedStage;
use wgpu::util::DeviceExt;

/// Longest line planned.
pub const MAX_MIXED_N: usize = 1 << 16;

/// The radices of `n`'s stages, 4 first, or None where `n` has another
/// prime factor (or is below 2).
pub fn radices(n: usize) -> Option<Vec<u32>> {
    if n < 2 {
        return None;
    }
    let mut rest = n;
    let mut out = Vec::new();
    for r in [4usize, 2, 3, 5] {
        while rest % r == 0 {
            out.push(r as u32);
            rest /= r;
        }
    }
    (rest == 1).then_some(out)
}

/// `exp(−2πi·m/N)` for m in 0 … N − 1, computed in f64, rounded once.
pub fn full_twiddles(n: usize) -> Vec<[f32; 2]> {
    (0..n)
        .map(|m| {
            let a = -2.0 * std::f64::consts::PI * m as f64 / n as f64;
            [a.cos() as f32, a.sin() as f32]
        })
        .collect()
}

/// Where a plan's lines lie in its buffers, in samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineLayout {
    /// Samples per line (only 2, 3 and 5 as prime factors; 2 … [`MAX_MIXED_N`]).
    pub n: usize,
    /// Lines transformed.
    pub lines: usize,
    /// Samples between the first samples of neighbouring lines.
    pub line_stride: usize,
    /// Samples between neighbouring samples of one line.
    pub elem_stride: usize,
    /// Batches of `lines` lines (1 for one set).
    pub batches: usize,
    /// Samples between the first samples of neighbouring batches.
    pub batch_stride: usize,
}

impl LineLayout {
    /// `lines` contiguous lines of `n` samples, one batch.
    pub fn rows(n: usize, lines: usize) -> Self {
        Self { n, lines, line_stride: n, elem_stride: 1, batches: 1, batch_stride: 0 }
    }

    /// The last sample the layout touches.
    fn last_sample(&self) -> usize {
        (self.batches - 1) * self.batch_stride + (self.lines - 1) * self.line_stride + (self.n - 1) * self.elem_stride
    }
}

/// A planned set of line transforms from `first` into whichever of
/// `first` and `second` [`GpuLineFft::ends_in_second`] names; both
/// buffers are the caller's.
pub struct GpuLineFft {
    pipeline: wgpu::ComputePipeline,
    stages: Vec<wgpu::BindGroup>,
    groups: [u32; 3],
}

impl GpuLineFft {
    /// Plans `layout`'s transforms, reading `first` and writing stage by
    /// stage into `second`, `first`, …; the buffers must hold every
    /// sample the layout touches.
    pub fn new(
        kernels: &GpuKernels,
        layout: LineLayout,
        first: &wgpu::Buffer,
        second: &wgpu::Buffer,
    ) -> Result<Self, String> {
        let LineLayout { n, lines, line_stride, elem_stride, batches, batch_stride } = layout;
        let radices = radices(n)
            .filter(|_| n <= MAX_MIXED_N)
            .ok_or_else(|| format!("n = {n} is invalid for the mixed-radix FFT: must be 2 … {MAX_MIXED_N} with no prime factor but 2, 3 and 5"))?;
        for (name, v) in [("lines", lines), ("batches", batches)] {
            if !(1..=65_535).contains(&v) {
                return Err(format!("{name} = {v} is invalid: must be between 1 and 65535"));
            }
        }
        let last = layout.last_sample();
        for (name, b) in [("first", first), ("second", second)] {
            if (last as u64 + 1) * 8 > b.size() {
                return Err(format!(
                    "the {name} buffer holds {} samples, the layout reaches sample {last}",
                    b.size() / 8
                ));
            }
        }
        let pipeline = kernels.compute(Kernel::MixedStage).clone();
        let bind_layout = pipeline.get_bind_group_layout(0);
        let twiddles = kernels.device().create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("windshield:fft_mixed:twiddles"),
            contents: bytemuck::cast_slice(&full_twiddles(n)),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let mut span = 1u32;
        let stages = radices
            .iter()
            .enumerate()
            .map(|(i, &radix)| {
                let p = MixedStage {
                    n: n as u32,
                    radix,
                    span,
                    lines: lines as u32,
                    line_stride: line_stride as u32,
                    elem_stride: elem_stride as u32,
                    batches: batches as u32,
                    batch_stride: batch_stride as u32,
                };
                span *= radix;
                let uniform = kernels.device().create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("windshield:fft_mixed:stage"),
                    contents: bytemuck::bytes_of(&p),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let (src, dst) = if i % 2 == 0 { (first, second) } else { (second, first) };
                kernels.bind_buffers(
                    &bind_layout,
                    "windshield:fft_mixed:stage",
                    &[(0, src), (1, dst), (2, &twiddles), (3, &uniform)],
                )
            })
            .collect();
        // No stage has more than N/2 butterflies a line (radix 2's).
        let most = n / 2;
        let groups = [most.div_ceil(64) as u32, lines as u32, batches as u32];
        Ok(Self { pipeline, stages, groups })
    }

    /// Whether the result ends in the second buffer (an odd number of stages).
    pub fn ends_in_second(&self) -> bool {
        self.stages.len() % 2 == 1
    }

    /// Dispatches [`GpuLineFft::encode`] records: one a stage.
    pub fn dispatches(&self) -> u32 {
        self.stages.len() as u32
    }

    /// Records the stages, in one compute pass (dispatches in a pass run in
    /// order, each seeing the previous one's writes).
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        self.encode_batches(encoder, self.groups[2] as usize);
    }

    /// As [`GpuLineFft::encode`] for the layout's first `batches` batches
    /// only (clamped to 1 … its batches): a plan made for a full batch of
    /// PSFs runs a frame's fewer.
    pub fn encode_batches(&self, encoder: &mut wgpu::CommandEncoder, batches: usize) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("windshield:fft_mixed"),
            timestamp_writes: None,
        });
        self.encode_batches_in(&mut pass, batches);
    }

    /// As [`GpuLineFft::encode_batches`], into a pass the caller has open.
    pub(crate) fn encode_batches_in(&self, pass: &mut wgpu::ComputePass, batches: usize) {
        let batches = (batches as u32).clamp(1, self.groups[2]);
        pass.set_pipeline(&self.pipeline);
        for group in &self.stages {
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(self.groups[0], self.groups[1], batches);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_split_into_their_radices() {
        assert_eq!(radices(4608), Some(vec![4, 4, 4, 4, 2, 3, 3]));
        assert_eq!(radices(7200), Some(vec![4, 4, 2, 3, 3, 5, 5]));
        assert_eq!(radices(16), Some(vec![4, 4]));
        assert_eq!(radices(2), Some(vec![2]));
        assert_eq!(radices(3566), None, "2·1783");
        assert_eq!(radices(1), None);
        for n in [4608usize, 7200, 90, 2048] {
            assert_eq!(radices(n).unwrap().iter().map(|&r| r as usize).product::<usize>(), n);
        }
    }
}
