//! [`ParamStage`]: the uniforms of many passes recorded into one command
//! encoder, each as its passes will read it, and sent in one upload.
//!
//! `Queue::write_buffer` takes effect when the next submission starts, so
//! two writes to one uniform buffer before a submission leave only the
//! second: a kernel whose parameters change between its dispatches (a
//! patch per streak direction, a PSF per source) had to submit after each
//! one. A stage instead appends each write to a staging buffer and records
//! a copy from there into the uniform, ordered with the passes around it;
//! [`ParamStage::submit`] uploads the staging bytes once and submits. A
//! frame's PSFs then cost one upload and one submission, not several each
//! (a submission wakes the driver's queue thread: the largest CPU cost of
//! a small PSF on lavapipe, docs/SPEED.md).

use super::kernels::GpuKernels;

/// Bytes of a staging buffer (more where one write is larger): a frame's
/// multi-scale PSFs need about 1.5 KiB each.
const CHUNK_BYTES: u64 = 64 << 10;

/// Staged copies start at multiples of this (wgpu's copy alignment is 4;
/// 16 keeps every struct on its natural boundary).
const ALIGN: u64 = 16;

struct Chunk {
    buffer: wgpu::Buffer,
    bytes: Vec<u8>,
}

/// Parameter writes staged for one submission (see the module docs).
pub struct ParamStage {
    kernels: GpuKernels,
    /// Staging buffers, the ones in use this submission first; the rest
    /// are kept for the next.
    chunks: Vec<Chunk>,
    used: usize,
}

impl ParamStage {
    /// An empty stage on `kernels`' device (buffers made on first use and
    /// kept).
    pub fn new(kernels: &GpuKernels) -> Self {
        Self { kernels: kernels.clone(), chunks: Vec::new(), used: 0 }
    }

    /// Records into `encoder` a copy of `bytes` into `dst` at byte
    /// `dst_offset`, which the passes recorded after it (and before the next
    /// write to the same bytes) read. `bytes.len()` and `dst_offset` must be
    /// multiples of 4 and `dst` must allow COPY_DST. Returns the bytes
    /// staged (uploaded at [`ParamStage::submit`]).
    pub fn write(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        dst: &wgpu::Buffer,
        dst_offset: u64,
        bytes: &[u8],
    ) -> Result<u64, String> {
        let len = bytes.len() as u64;
        if len == 0 {
            return Ok(0);
        }
        if len % 4 != 0 || dst_offset % 4 != 0 || dst_offset + len > dst.size() {
            return Err(format!(
                "parameter write of {len} bytes at {dst_offset} into a buffer of {}: both must be multiples of 4 \
                 and within the buffer",
                dst.size()
            ));
        }
        let fits = |c: &Chunk| c.bytes.len() as u64 + len <= c.buffer.size();
        if self.used == 0 || !fits(&self.chunks[self.used - 1]) {
            // The next kept buffer if it is large enough, else a new one in
            // its place.
            let size = CHUNK_BYTES.max(len.next_multiple_of(ALIGN));
            if self.chunks.len() <= self.used {
                self.chunks.push(self.chunk(size));
            } else if self.chunks[self.used].buffer.size() < len {
                self.chunks[self.used] = self.chunk(size);
            }
            self.used += 1;
        }
        let chunk = &mut self.chunks[self.used - 1];
        let at = chunk.bytes.len() as u64;
        chunk.bytes.extend_from_slice(bytes);
        chunk.bytes.resize(chunk.bytes.len().next_multiple_of(ALIGN as usize), 0);
        encoder.copy_buffer_to_buffer(&chunk.buffer, at, dst, dst_offset, len);
        Ok(len)
    }

    fn chunk(&self, size: u64) -> Chunk {
        let usage = wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        Chunk { buffer: self.kernels.buffer(size as usize, usage, "windshield:param_stage"), bytes: Vec::new() }
    }

    /// Uploads what was staged (one write a staging buffer in use) and
    /// submits `commands`, which must hold every encoder the writes were
    /// recorded into; the stage is then empty and ready for the next
    /// submission. A write for a later submission lands after this one's
    /// copies have run (the queue orders them), so the buffers are reused.
    pub fn submit(&mut self, queue: &wgpu::Queue, commands: impl IntoIterator<Item = wgpu::CommandBuffer>) {
        for chunk in &mut self.chunks[..self.used] {
            queue.write_buffer(&chunk.buffer, 0, &chunk.bytes);
            chunk.bytes.clear();
        }
        self.used = 0;
        queue.submit(commands);
    }

    /// Forgets what was staged since the last submission (its encoder was
    /// dropped unsubmitted, after an error).
    pub fn clear(&mut self) {
        for chunk in &mut self.chunks[..self.used] {
            chunk.bytes.clear();
        }
        self.used = 0;
    }

    /// Bytes staged since the last submission.
    pub fn staged_bytes(&self) -> u64 {
        self.chunks[..self.used].iter().map(|c| c.bytes.len() as u64).sum()
    }
}
