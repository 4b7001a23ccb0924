//! GPU timestamps: each timed pass writes a begin/end pair into one query
//! set, at slots named by [`PsfPass`], [`MaskPass`] and [`ConvolutionPass`] so that the
//! encoder and the reader cannot disagree about where a pass's time is.

use super::readback::read_back;

/// The timed passes of one PSF, in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PsfPass {
    /// Mask × chirp with the shift folded in.
    Chirp,
    /// FFT along rows.
    Rows,
    /// FFT along columns.
    Columns,
    /// Scaled |·|² with the shift folded in.
    Intensity,
}

impl PsfPass {
    /// Every pass, in order.
    pub const ALL: [PsfPass; 4] = [PsfPass::Chirp, PsfPass::Rows, PsfPass::Columns, PsfPass::Intensity];

    /// Its pair's index.
    pub fn pair(self) -> u32 {
        self as u32
    }
}

/// The timed passes of one mask made on the GPU (`residue.wgsl`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskPass {
    /// Each wiper's table of the stroke accumulation.
    Tables,
    /// Every sample's residue.
    Samples,
    /// The pupil and the foreshortening.
    Pupil,
}

impl MaskPass {
    /// Every pass, in order.
    pub const ALL: [MaskPass; 3] = [MaskPass::Tables, MaskPass::Samples, MaskPass::Pupil];

    /// Its pair's index.
    pub fn pair(self) -> u32 {
        self as u32
    }
}

/// GPU time of each pass of one mask, seconds (from timestamp queries).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MaskTimes {
    /// Each wiper's table of the stroke accumulation.
    pub tables_s: f64,
    /// Every sample's residue.
    pub samples_s: f64,
    /// The pupil and the foreshortening.
    pub pupil_s: f64,
}

impl MaskTimes {
    /// All passes, seconds.
    pub fn total_s(&self) -> f64 {
        self.tables_s + self.samples_s + self.pupil_s
    }

    /// From the spans of [`Timestamps::pair_spans_blocking`], by [`MaskPass`].
    pub(crate) fn from_spans(span: &[f64]) -> Self {
        let at = |p: MaskPass| span.get(p.pair() as usize).copied().unwrap_or(0.0);
        Self { tables_s: at(MaskPass::Tables), samples_s: at(MaskPass::Samples), pupil_s: at(MaskPass::Pupil) }
    }
}

/// The timed passes of one convolved frame: the two forward transforms
/// (image fields a and b, rows and columns each), the multiply, the two
/// transforms back, the composite.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConvolutionPass {
    /// HDR texels into the two fields.
    Bright,
    /// Forward transform of field `.0` (0: R + iG, 1: B); rows then columns.
    Forward(u32),
    /// Spectrum × kernel spectrum.
    Multiply,
    /// Transform back of field `.0`; rows then columns.
    Back(u32),
    /// The additive fullscreen pass.
    Composite,
}

impl ConvolutionPass {
    /// Pairs written per frame: bright 1, each of four transforms 2 (rows,
    /// columns), multiply 1, composite 1.
    pub const PAIRS: u32 = 11;

    /// Its (first) pair's index; a transform's columns are the next pair.
    pub fn pair(self) -> u32 {
        match self {
            ConvolutionPass::Bright => 0,
            ConvolutionPass::Forward(field) => 1 + 2 * field.min(1),
            ConvolutionPass::Multiply => 5,
            ConvolutionPass::Back(field) => 6 + 2 * field.min(1),
            ConvolutionPass::Composite => 10,
        }
    }
}

/// GPU time of each pass of one PSF, seconds (from timestamp queries).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PassTimes {
    /// Mask × chirp with the shift folded in.
    pub chirp_s: f64,
    /// FFT along rows.
    pub rows_s: f64,
    /// FFT along columns.
    pub columns_s: f64,
    /// Scaled |·|² with the shift folded in.
    pub intensity_s: f64,
}

impl PassTimes {
    /// All passes, seconds.
    pub fn total_s(&self) -> f64 {
        self.chirp_s + self.rows_s + self.columns_s + self.intensity_s
    }

    /// The FFT passes (rows and columns), seconds.
    pub fn fft_s(&self) -> f64 {
        self.rows_s + self.columns_s
    }

    /// From the spans of [`Timestamps::pair_spans_blocking`], by [`PsfPass`].
    pub(crate) fn from_spans(span: &[f64]) -> Self {
        let at = |p: PsfPass| span.get(p.pair() as usize).copied().unwrap_or(0.0);
        Self {
            chirp_s: at(PsfPass::Chirp),
            rows_s: at(PsfPass::Rows),
            columns_s: at(PsfPass::Columns),
            intensity_s: at(PsfPass::Intensity),
        }
    }
}

impl std::ops::AddAssign for PassTimes {
    fn add_assign(&mut self, o: Self) {
        self.chirp_s += o.chirp_s;
        self.rows_s += o.rows_s;
        self.columns_s += o.columns_s;
        self.intensity_s += o.intensity_s;
    }
}

/// GPU timestamp queries written in begin/end pairs by the passes of one
/// submission, resolved into a readable buffer.
pub(crate) struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    count: u32,
    period_ns: f64,
}

impl Timestamps {
    /// `pairs` begin/end pairs, or None where the device lacks `TIMESTAMP_QUERY`.
    pub(crate) fn new(device: &wgpu::Device, queue: &wgpu::Queue, pairs: u32, label: &str) -> Option<Self> {
        if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let count = 2 * pairs;
        let set = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some(label),
            ty: wgpu::QueryType::Timestamp,
            count,
        });
        let buffer = |usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: count as u64 * 8,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let (resolve, readback) = (buffer(U::QUERY_RESOLVE | U::COPY_SRC), buffer(U::MAP_READ | U::COPY_DST));
        Some(Self { set, resolve, readback, count, period_ns: queue.get_timestamp_period() as f64 })
    }

    /// The compute-pass writes of pair `pair`.
    pub(crate) fn compute_writes(&self, pair: u32) -> wgpu::ComputePassTimestampWrites<'_> {
        wgpu::ComputePassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(2 * pair),
            end_of_pass_write_index: Some(2 * pair + 1),
        }
    }

    /// The render-pass writes of pair `pair`.
    pub(crate) fn render_writes(&self, pair: u32) -> wgpu::RenderPassTimestampWrites<'_> {
        wgpu::RenderPassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(2 * pair),
            end_of_pass_write_index: Some(2 * pair + 1),
        }
    }

    /// Records the resolve and the copy for [`Timestamps::pair_spans_blocking`].
    pub(crate) fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.resolve_query_set(&self.set, 0..self.count, &self.resolve, 0);
        encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, self.count as u64 * 8);
    }

    /// Seconds between each pair's begin and end, once the submission that
    /// resolved them is done (blocks).
    pub(crate) fn pair_spans_blocking(&self, device: &wgpu::Device) -> Result<Vec<f64>, String> {
        let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(&read_back(device, &self.readback)?);
        Ok(ticks.chunks_exact(2).map(|p| p[1].saturating_sub(p[0]) as f64 * self.period_ns * 1e-9).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_timed_pass_has_its_own_pair() {
        let psf: Vec<u32> = PsfPass::ALL.iter().map(|p| p.pair()).collect();
        assert_eq!(psf, [0, 1, 2, 3]);
        let mask: Vec<u32> = MaskPass::ALL.iter().map(|p| p.pair()).collect();
        assert_eq!(mask, [0, 1, 2]);
        let mut conv = vec![ConvolutionPass::Bright.pair(), ConvolutionPass::Multiply.pair()];
        for f in 0..2 {
            // A transform takes two pairs: rows, then columns.
            conv.extend([ConvolutionPass::Forward(f).pair(), ConvolutionPass::Forward(f).pair() + 1]);
            conv.extend([ConvolutionPass::Back(f).pair(), ConvolutionPass::Back(f).pair() + 1]);
        }
        conv.push(ConvolutionPass::Composite.pair());
        conv.sort();
        assert_eq!(conv, (0..ConvolutionPass::PAIRS).collect::<Vec<_>>());
    }
}
