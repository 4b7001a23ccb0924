//! [`PendingEdge`]: a few of a PSF's scalars read back without a wait.

use std::sync::{Arc, Mutex};

/// A PSF's edge over its peak and its brightest sample along the ray
/// (sr⁻¹), on their way back to the CPU without a wait: 16 bytes of a
/// batch's copies ([`EdgeCopies`]), mapped when the GPU has run them. The
/// one readback a multi-scale PSF that stays on the GPU makes: the CPU
/// widens the reach of a source whose streak is still visible at the edge
/// of its drawing.
#[derive(Clone)]
pub struct PendingEdge {
    device: wgpu::Device,
    /// Every PSF's values of the batch, once mapped.
    values: Arc<Mutex<Option<Vec<[f32; 2]>>>>,
    /// This PSF's among them.
    index: usize,
}

impl PendingEdge {
    fn arrived(&self) -> Option<[f32; 2]> {
        self.values.lock().unwrap_or_else(|e| e.into_inner()).as_ref().and_then(|v| v.get(self.index).copied())
    }

    /// The values once they have arrived (the device is polled, never
    /// waited for).
    pub fn get(&self) -> Option<[f32; 2]> {
        self.arrived().or_else(|| {
            let _ = self.device.poll(wgpu::PollType::Poll);
            self.arrived()
        })
    }

    /// The values, waiting for the GPU to run the copy if they have not
    /// arrived: for [`crate::PsfScheduling::WithinFrame`], whose frames
    /// must not depend on how fast the GPU is. None only if the mapping
    /// failed (a lost device).
    pub fn wait(&self) -> Option<[f32; 2]> {
        self.get().or_else(|| {
            let _ = self.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: None });
            self.arrived()
        })
    }
}

impl std::fmt::Debug for PendingEdge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PendingEdge({:?})", self.arrived())
    }
}

impl PartialEq for PendingEdge {
    fn eq(&self, o: &Self) -> bool {
        Arc::ptr_eq(&self.values, &o.values) && self.index == o.index
    }
}

/// The copies of a batch's [`PendingEdge`] values, recorded into an
/// encoder not yet submitted, into one buffer: [`EdgeCopies::start`] maps
/// it once the encoder is submitted (a buffer cannot be mapped while
/// unsubmitted commands use it), so that a frame's PSFs read back once
/// however many of them measure their edge.
pub struct EdgeCopies {
    device: wgpu::Device,
    /// 16 bytes a copy; none until the first.
    buffer: Option<wgpu::Buffer>,
    capacity: usize,
    count: usize,
}

impl EdgeCopies {
    /// Room for `capacity` copies on `device`.
    pub(crate) fn new(device: &wgpu::Device, capacity: usize) -> Self {
        Self { device: device.clone(), buffer: None, capacity, count: 0 }
    }

    /// Records the copy of the two f32s at byte `offset` and `offset` + 12
    /// of `source` (which must allow COPY_SRC) into `encoder`, 16 bytes,
    /// and returns its index; None once `capacity` copies are recorded.
    pub(crate) fn record(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        source: &wgpu::Buffer,
        offset: u64,
    ) -> Option<usize> {
        if self.count >= self.capacity {
            return None;
        }
        let capacity = self.capacity;
        let device = &self.device;
        let buffer = self.buffer.get_or_insert_with(|| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("windshield:pending_edges"),
                size: 16 * capacity as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        });
        encoder.copy_buffer_to_buffer(source, offset, buffer, 16 * self.count as u64, 16);
        self.count += 1;
        Some(self.count - 1)
    }

    /// Maps the copies when the GPU has run them, never waiting (call once
    /// the encoder they were recorded into has been submitted): one
    /// [`PendingEdge`] per copy, in the order recorded.
    pub fn start(self) -> Vec<PendingEdge> {
        let values = Arc::new(Mutex::new(None));
        if let Some(buffer) = self.buffer.filter(|_| self.count > 0) {
            let (into, mapped, count) = (values.clone(), buffer.clone(), self.count);
            buffer.slice(..16 * count as u64).map_async(wgpu::MapMode::Read, move |r| {
                if r.is_ok() {
                    let v: Vec<[f32; 4]> =
                        bytemuck::pod_collect_to_vec(&mapped.slice(..16 * count as u64).get_mapped_range());
                    *into.lock().unwrap_or_else(|e| e.into_inner()) = Some(v.iter().map(|v| [v[0], v[3]]).collect());
                    mapped.unmap();
                }
            });
        }
        (0..self.count)
            .map(|index| PendingEdge { device: self.device.clone(), values: values.clone(), index })
            .collect()
    }
}
