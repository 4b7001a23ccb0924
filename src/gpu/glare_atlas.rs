//! [`GlareAtlas`]: every drawn glare PSF of a device in texture arrays that
//! stay on the GPU, one slot per PSF, recycled when its source leaves.
//!
//! A page is one `Rgba16Float` 2-D array texture per PSF side, with the
//! whole 2×2-mean mip chain, and beside it a storage buffer of one `f32`
//! per layer: the slot's scale (the PSF's transmitted fraction times its
//! peak's share of the light, the factor that turns a peak-normalised
//! texel back into light). The glare pass reads both, so whoever fills a
//! slot (the CPU's baked bytes today, a compute pass tomorrow) also sets
//! its brightness, and the frame never needs the PSF on the CPU
//! (the glare bake, `GlareBaker`, fills slots on the GPU).
//!
//! A full page grows by doubling its layers: the new texture and buffer
//! are filled from the old ones by GPU copies, so growth uploads nothing.

use super::work::GpuWork;

/// Layers a new page starts with.
const FIRST_LAYERS: u32 = 4;

/// Where one PSF lives in the atlas.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AtlasSlot {
    /// The page (one per PSF side).
    pub page: usize,
    /// The layer in that page's texture array.
    pub layer: u32,
}

struct Page {
    side: u32,
    mips: u32,
    layers: u32,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    scales: wgpu::Buffer,
    /// Layers not in use, the lowest last (so slots stay packed).
    free: Vec<u32>,
    /// Bumped each time the texture or buffer is replaced: a bind group
    /// made for an older generation must be made again.
    generation: u64,
}

/// The glare atlas of one device.
pub struct GlareAtlas {
    device: wgpu::Device,
    pages: Vec<Page>,
    max_layers: u32,
    id: u64,
}

/// Mip levels of a side-`n` texture down to 1×1 (the optics crate's chain).
fn mip_count(side: u32) -> u32 {
    side.max(1).trailing_zeros() + 1
}

/// Bytes of a side-`n` Rgba16Float texture with its whole mip chain.
pub fn mip_chain_bytes(side: u32) -> u64 {
    (0..mip_count(side)).map(|k| 8 * ((side >> k).max(1) as u64).pow(2)).sum()
}

impl GlareAtlas {
    /// An empty atlas on `device` (pages are made as PSFs arrive).
    pub fn new(device: &wgpu::Device) -> Self {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        Self {
            device: device.clone(),
            pages: Vec::new(),
            max_layers: device.limits().max_texture_array_layers,
            id: NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        }
    }

    /// This atlas's identity, unique in the process: a slot kept across a
    /// device's loss names the atlas it belongs to.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// The device the atlas lives on.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// Slots in use, over all pages.
    pub fn occupied(&self) -> usize {
        self.pages.iter().map(|p| (p.layers as usize) - p.free.len()).sum()
    }

    /// Layers allocated, over all pages (what the atlas holds in memory).
    pub fn capacity(&self) -> usize {
        self.pages.iter().map(|p| p.layers as usize).sum()
    }

    /// Bytes of GPU memory the pages hold (textures and scale buffers).
    pub fn memory_bytes(&self) -> u64 {
        self.pages.iter().map(|p| p.layers as u64 * (mip_chain_bytes(p.side) + 4)).sum()
    }

    /// The PSF side of `page`.
    pub fn side(&self, page: usize) -> Option<u32> {
        self.pages.get(page).map(|p| p.side)
    }

    /// The array view, the scale buffer and the generation of `page`.
    pub fn page(&self, page: usize) -> Option<(&wgpu::TextureView, &wgpu::Buffer, u64)> {
        self.pages.get(page).map(|p| (&p.view, &p.scales, p.generation))
    }

    /// The texture of `page` (for tests and for passes that write slots).
    pub fn texture(&self, page: usize) -> Option<&wgpu::Texture> {
        self.pages.get(page).map(|p| &p.texture)
    }

    /// Stores a baked PSF in a new slot: `mip_chain` is the side-`side`
    /// Rgba16Float texture with its whole mip chain, level 0 first
    /// (`windshield_optics::storage::rgba16f_mip_chain`), `scale` its
    /// brightness factor (see the module docs). Refuses a side that is not
    /// a power of two, bytes of the wrong length, a non-finite or negative
    /// scale, and a page already at the device's array-layer limit.
    pub fn insert(
        &mut self,
        queue: &wgpu::Queue,
        side: u32,
        mip_chain: &[u8],
        scale: f32,
    ) -> Result<(AtlasSlot, GpuWork), String> {
        self.check_side(side)?;
        if mip_chain.len() as u64 != mip_chain_bytes(side) {
            return Err(format!(
                "glare atlas: {} bytes for a {side}² mip chain, expected {}",
                mip_chain.len(),
                mip_chain_bytes(side)
            ));
        }
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(format!("glare atlas: scale {scale} must be finite and ≥ 0"));
        }
        let slot = self.reserve(queue, side)?;
        let page = &self.pages[slot.page];
        let mut offset = 0usize;
        for level in 0..page.mips {
            let s = (side >> level).max(1);
            let bytes = 8 * (s as usize) * (s as usize);
            queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &page.texture,
                    mip_level: level,
                    origin: wgpu::Origin3d { x: 0, y: 0, z: slot.layer },
                    aspect: wgpu::TextureAspect::All,
                },
                &mip_chain[offset..offset + bytes],
                wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(8 * s), rows_per_image: Some(s) },
                wgpu::Extent3d { width: s, height: s, depth_or_array_layers: 1 },
            );
            offset += bytes;
        }
        queue.write_buffer(&page.scales, 4 * slot.layer as u64, &scale.to_le_bytes());
        Ok((slot, GpuWork { readbacks: 0, upload_bytes: offset as u64 + 4, dispatches: 0 }))
    }

    /// Refuses a side that is not a power of two or larger than the
    /// device's textures.
    fn check_side(&self, side: u32) -> Result<(), String> {
        let max = self.device.limits().max_texture_dimension_2d;
        if !side.is_power_of_two() || side > max {
            return Err(format!("glare atlas: side {side} must be a power of two no larger than {max}"));
        }
        Ok(())
    }

    /// Frees `slot` for the next PSF (its texels are left as they are and
    /// drawn by nobody). A slot freed twice or never given is ignored.
    pub fn remove(&mut self, slot: AtlasSlot) {
        if let Some(p) = self.pages.get_mut(slot.page)
            && slot.layer < p.layers
            && !p.free.contains(&slot.layer)
        {
            p.free.push(slot.layer);
            // Lowest last: pop() hands out the lowest free layer.
            p.free.sort_unstable_by(|a, b| b.cmp(a));
        }
    }

    /// A free slot of `side` for a PSF written on the GPU (its texels and
    /// scale as they were: the glare bake fills them), its page made
    /// or grown as needed. Refuses a side that is not a power of two or
    /// larger than the device's textures.
    pub fn reserve(&mut self, queue: &wgpu::Queue, side: u32) -> Result<AtlasSlot, String> {
        self.check_side(side)?;
        let page = match self.pages.iter().position(|p| p.side == side) {
            Some(i) => i,
            None => {
                let p = self.make_page(side, FIRST_LAYERS.min(self.max_layers), 0);
                self.pages.push(p);
                self.pages.len() - 1
            }
        };
        if self.pages[page].free.is_empty() {
            self.grow(queue, page)?;
        }
        let layer = self.pages[page].free.pop().ok_or("glare atlas: no free layer after growing")?;
        Ok(AtlasSlot { page, layer })
    }

    fn make_page(&self, side: u32, layers: u32, generation: u64) -> Page {
        let mips = mip_count(side);
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("windshield:glare_atlas"),
            size: wgpu::Extent3d { width: side, height: side, depth_or_array_layers: layers },
            mip_level_count: mips,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba16Float,
            // Copy source and destination: a page grows by GPU copies; storage:
            // the bake writes slots on the GPU (Rgba16Float is a storage
            // format of core WebGPU).
            usage: wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::STORAGE_BINDING
                | wgpu::TextureUsages::COPY_DST
                | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor {
            label: Some("windshield:glare_atlas:view"),
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let scales = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("windshield:glare_atlas:scales"),
            size: 4 * layers as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        Page { side, mips, layers, texture, view, scales, free: (0..layers).rev().collect(), generation }
    }

    /// Doubles the layers of `page`, copying what it holds on the GPU.
    fn grow(&mut self, queue: &wgpu::Queue, page: usize) -> Result<(), String> {
        let old = &self.pages[page];
        if old.layers >= self.max_layers {
            return Err(format!(
                "glare atlas: {} PSFs of side {} in use, the device's limit of array layers",
                old.layers, old.side
            ));
        }
        let layers = (old.layers * 2).min(self.max_layers);
        let mut next = self.make_page(old.side, layers, old.generation + 1);
        next.free = (old.layers..layers).rev().collect();
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:glare_atlas:grow") });
        for level in 0..old.mips {
            let s = (old.side >> level).max(1);
            fn at(texture: &wgpu::Texture, mip_level: u32) -> wgpu::TexelCopyTextureInfo<'_> {
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                }
            }
            encoder.copy_texture_to_texture(
                at(&old.texture, level),
                at(&next.texture, level),
                wgpu::Extent3d { width: s, height: s, depth_or_array_layers: old.layers },
            );
        }
        encoder.copy_buffer_to_buffer(&old.scales, 0, &next.scales, 0, 4 * old.layers as u64);
        queue.submit([encoder.finish()]);
        next.free.extend(old.free.iter().copied());
        next.free.sort_unstable_by(|a, b| b.cmp(a));
        self.pages[page] = next;
        Ok(())
    }
}
