//! [`GpuWork`]: what a piece of the plugin's GPU work asks of the CPU and
//! the bus, counted where it is recorded (a GPU's own time is in
//! [`super::timestamps`]).

/// Counts of one piece of GPU work: buffer maps read back, bytes written
/// from the CPU into GPU buffers and textures, and compute dispatches.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GpuWork {
    /// Buffer maps read back (each one a wait for the GPU).
    pub readbacks: u32,
    /// Bytes written from the CPU (`write_buffer`, `write_texture`, new
    /// textures' data).
    pub upload_bytes: u64,
    /// Compute dispatches recorded.
    pub dispatches: u32,
}

impl std::ops::AddAssign for GpuWork {
    fn add_assign(&mut self, o: Self) {
        self.readbacks += o.readbacks;
        self.upload_bytes += o.upload_bytes;
        self.dispatches += o.dispatches;
    }
}
