//! [`PendingEdge`]: a few of a PSF's scalars read back without a wait.

use std::sync::{Arc, Mutex};

/// A PSF's edge over its peak and its brightest sample along the ray
/// (sr⁻¹), on their way back to the CPU without a wait: a 16-byte copy,
/// mapped when the GPU has run it. The one readback a multi-scale PSF that
/// stays on the GPU makes: the CPU widens the reach of a source whose
/// streak is still visible at the edge of its drawing.
pub struct PendingEdge {
    device: wgpu::Device,
    value: Arc<Mutex<Option<[f32; 2]>>>,
}

impl PendingEdge {
    /// The values once they have arrived (the device is polled, never
    /// waited for).
    pub fn get(&self) -> Option<[f32; 2]> {
        let ready = |v: &Self| *v.value.lock().unwrap_or_else(|e| e.into_inner());
        ready(self).or_else(|| {
            let _ = self.device.poll(wgpu::PollType::Poll);
            ready(self)
        })
    }

    /// The values, waiting for the GPU to run the copy if they have not
    /// arrived: for [`crate::PsfScheduling::WithinFrame`], whose frames
    /// must not depend on how fast the GPU is. None only if the mapping
    /// failed (a lost device).
    pub fn wait(&self) -> Option<[f32; 2]> {
        self.get().or_else(|| {
            let _ = self.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: None });
            *self.value.lock().unwrap_or_else(|e| e.into_inner())
        })
    }
}

impl std::fmt::Debug for PendingEdge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PendingEdge({:?})", *self.value.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

impl PartialEq for PendingEdge {
    fn eq(&self, o: &Self) -> bool {
        Arc::ptr_eq(&self.value, &o.value)
    }
}

/// The copy of a [`PendingEdge`]'s values recorded into an encoder not
/// yet submitted: [`EdgeCopy::start`] begins the readback once it is (a
/// buffer cannot be mapped while unsubmitted commands use it).
pub struct EdgeCopy {
    device: wgpu::Device,
    buffer: wgpu::Buffer,
}

impl EdgeCopy {
    /// Records the copy of the two f32s at byte `offset` and `offset` + 12
    /// of `source` (which must allow COPY_SRC) into `encoder`: 16 bytes.
    pub(crate) fn record(
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        source: &wgpu::Buffer,
        offset: u64,
    ) -> Self {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("windshield:pending_edge"),
            size: 16,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_buffer_to_buffer(source, offset, &buffer, 0, 16);
        EdgeCopy { device: device.clone(), buffer }
    }

    /// Maps the copy when the GPU has run it, never waiting: call once the
    /// encoder it was recorded into has been submitted.
    pub fn start(self) -> PendingEdge {
        let value = Arc::new(Mutex::new(None));
        let (into, mapped) = (value.clone(), self.buffer.clone());
        self.buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            if r.is_ok() {
                let v: [f32; 4] = bytemuck::pod_read_unaligned(&mapped.slice(..).get_mapped_range());
                *into.lock().unwrap_or_else(|e| e.into_inner()) = Some([v[0], v[3]]);
                mapped.unmap();
            }
        });
        PendingEdge { device: self.device, value }
    }
}
