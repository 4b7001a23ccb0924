//! [`ParamStage`]: the uniforms of many passes recorded into one command
//! encoder, each as its passes will read it, and sent in one upload.
//!
//! `Queue::write_buffer` takes effect when the next submission starts, so
//! two writes to one uniform buffer before a submission leave only the
//! second: a kernel whose parameters change between its dispatches (a
//! patch per streak direction, a PSF per source) had to submit after each
//! one. A stage instead writes each into a mapped staging buffer and
//! records a copy from there into the uniform, ordered with the passes
//! around it; [`ParamStage::submit`] closes the staging buffers and
//! submits. A frame's PSFs then cost one submission, not several each (a
//! submission is the largest fixed CPU cost of a small PSF, docs/SPEED.md).

use super::kernels::GpuKernels;

/// Bytes of a staging buffer (more where one write is larger): a frame's
/// multi-scale PSFs need about 1.5 KiB each.
const CHUNK_BYTES: u64 = 64 << 10;

/// Parameter writes staged for one submission (see the module docs).
///
/// The staging buffers are wgpu's [`wgpu::util::StagingBelt`]: buffers
/// that stay mapped for writing while they are filled, are unmapped for the
/// submission that copies from them, and are mapped again once that
/// submission is done (the map completes in a later submission's or poll's
/// maintenance, with nothing waiting for it). `Queue::write_buffer` made a
/// new staging buffer per call and destroyed it after the submission, which
/// cost about a tenth of a frame's PSF job on the CPU (docs/SPEED.md).
pub struct ParamStage {
    belt: wgpu::util::StagingBelt,
    /// Bytes written since the last submission.
    staged: u64,
}

impl ParamStage {
    /// An empty stage on `kernels`' device (buffers made on first use and
    /// kept).
    pub fn new(kernels: &GpuKernels) -> Self {
        Self { belt: wgpu::util::StagingBelt::new(kernels.device().clone(), CHUNK_BYTES), staged: 0 }
    }

    /// Records into `encoder` a copy of `bytes` into `dst` at byte
    /// `dst_offset`, which the passes recorded after it (and before the next
    /// write to the same bytes) read. `bytes.len()` and `dst_offset` must be
    /// multiples of 4 and `dst` must allow COPY_DST. Returns the bytes
    /// staged (sent with [`ParamStage::submit`]).
    pub fn write(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        dst: &wgpu::Buffer,
        dst_offset: u64,
        bytes: &[u8],
    ) -> Result<u64, String> {
        let len = bytes.len() as u64;
        let Some(size) = wgpu::BufferSize::new(len) else {
            return Ok(0);
        };
        if len % 4 != 0 || dst_offset % 4 != 0 || dst_offset + len > dst.size() {
            return Err(format!(
                "parameter write of {len} bytes at {dst_offset} into a buffer of {}: both must be multiples of 4 \
                 and within the buffer",
                dst.size()
            ));
        }
        self.belt.write_buffer(encoder, dst, dst_offset, size).copy_from_slice(bytes);
        self.staged += len;
        Ok(len)
    }

    /// Closes what was staged and submits `commands`, which must hold every
    /// encoder the writes were recorded into; the stage is then empty and
    /// ready for the next submission (its buffers return to it once this
    /// submission's copies have run).
    pub fn submit(&mut self, queue: &wgpu::Queue, commands: impl IntoIterator<Item = wgpu::CommandBuffer>) {
        self.belt.finish();
        queue.submit(commands);
        self.belt.recall();
        self.staged = 0;
    }

    /// Forgets what was staged since the last submission (its encoder was
    /// dropped unsubmitted, after an error).
    pub fn clear(&mut self) {
        if self.staged > 0 {
            self.belt.finish();
            self.belt.recall();
            self.staged = 0;
        }
    }

    /// Bytes staged since the last submission.
    pub fn staged_bytes(&self) -> u64 {
        self.staged
    }
}
