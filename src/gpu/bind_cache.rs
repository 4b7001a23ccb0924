//! [`BindCache`]: a plan's bind groups, made once for the buffers they bind.
//!
//! A PSF's passes bind the same buffers every time its plan runs (the
//! plan's own, its owner's uniforms, the residue's patch), and making a
//! bind group costs the CPU a validation in wgpu and a descriptor set in the
//! driver. Kept, they cut the CPU time of recording a multi-scale PSF on
//! lavapipe from 0.97 to 0.77 ms (`benches/gpu_multiscale.rs`). A hit
//! allocates its key (a few buffer handles); searching the entries in order
//! instead, which allocates nothing, measured slower (0.78–0.87 against
//! 0.69–0.79 ms, two runs each, back to back).

use super::kernels::{GpuKernels, Kernel};
use std::collections::HashMap;

/// Bind groups kept, keyed by the kernel and the (binding, buffer) pairs
/// they bind (wgpu buffers compare by identity). An owner keeps one beside
/// the buffers it binds, so that they are dropped together; a cache that
/// reaches [`BindCache::MAX_KEPT`] starts over, so that groups of buffers
/// since replaced (a grown patch buffer) do not keep them alive for long.
#[derive(Default)]
pub(crate) struct BindCache {
    groups: HashMap<(Kernel, Vec<(u32, wgpu::Buffer)>), wgpu::BindGroup>,
}

impl BindCache {
    /// The most groups one cache keeps.
    pub const MAX_KEPT: usize = 32;

    /// `kernel`'s group 0 over `buffers`: the one made before for the same
    /// buffers, else a new one (kept).
    pub fn get(
        &mut self,
        kernels: &GpuKernels,
        kernel: Kernel,
        label: &str,
        buffers: &[(u32, &wgpu::Buffer)],
    ) -> wgpu::BindGroup {
        let key = (kernel, buffers.iter().map(|(b, buffer)| (*b, (*buffer).clone())).collect::<Vec<_>>());
        if let Some(group) = self.groups.get(&key) {
            return group.clone();
        }
        if self.groups.len() >= Self::MAX_KEPT {
            self.groups.clear();
        }
        let pipeline = kernels.compute(kernel);
        let group = kernels.bind_buffers(&pipeline.get_bind_group_layout(0), label, buffers);
        self.groups.insert(key, group.clone());
        group
    }

    /// Forgets every group (their buffers are being replaced).
    pub fn clear(&mut self) {
        self.groups.clear();
    }
}
