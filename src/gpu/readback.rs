//! Blocking readback, for tests, benchmarks and the PSF jobs that run on
//! a pool thread (never on a frame's thread).

/// Blocks until `buffer` (mapped for reading) holds the GPU's results and
/// returns its bytes.
pub(crate) fn read_back(device: &wgpu::Device, buffer: &wgpu::Buffer) -> Result<Vec<u8>, String> {
    let slice = buffer.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| format!("GPU poll failed: {e}"))?;
    rx.recv().map_err(|e| e.to_string())?.map_err(|e| format!("readback failed: {e}"))?;
    let bytes = slice.get_mapped_range().to_vec();
    buffer.unmap();
    Ok(bytes)
}

/// Little-endian f32s of `bytes` (a whole number of them).
pub(crate) fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytemuck::pod_collect_to_vec(bytes)
}
