//! The residue on one windshield: the optics crate's wiper system (the
//! stroke history), the windshield-wide texture, and the mask image the app
//! can read. Built from the settings' residue, seed, glass size and mask
//! size; the blades come from the [`crate::Wiper`]s.

use crate::settings::{Residue, Windshield};
use bevy::asset::RenderAssetUsages;
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat, TextureUsages};
use std::sync::Arc;
use windshield_optics::wiper::texture::{ResidueTexture, TexelRect};
use windshield_optics::wiper::texture_layout::{TextureLayout, TexturePass};
use windshield_optics::wiper::{SweepSegment, WiperArm, WiperMode, WiperSystem};

/// The windshield's residue as an image the user can read: `R32Float`
/// amplitude transmittance in [0, 1], glass UV space (row 0 at the top of
/// the glass), `Windshield::mask_size` texels, updated only where blades pass.
#[derive(Component, Clone, Debug, PartialEq, Eq)]
pub struct WindshieldMask {
    /// The image asset.
    pub image: Handle<Image>,
}

/// The mask texels written this frame, as rectangles (empty on frames the
/// wipers were parked). Where the app renders, the render world copies
/// exactly these rectangles to the mask's texture.
#[derive(Component, Clone, Debug, Default, PartialEq, Eq)]
pub struct MaskChanges {
    /// `[min, max)` texel rectangles.
    pub rects: Vec<URect>,
    /// Whether the GPU makes these texels, from the wiper state
    /// ([`crate::MaskCompute`]): the image's data in the main world then
    /// does not hold them.
    pub on_gpu: bool,
}

/// Present (inserted by the plugin) where a render sub-app copies the
/// mask's changed rectangles to its texture. The mask image is written
/// without change events, so Bevy never re-extracts and re-uploads it
/// whole; a new or resized mask image is uploaded whole once, by Bevy.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub(crate) struct MaskRectUploads;

/// The residue state of one windshield (on its camera, made by the plugin).
#[derive(Component)]
pub struct WindshieldResidue {
    pub(crate) wipers: WiperSystem,
    /// The blades `wipers` was built from.
    pub(crate) arms: Vec<WiperArm>,
    /// The last blades refused (so they are not rebuilt every frame).
    pub(crate) rejected_arms: Vec<WiperArm>,
    pub(crate) texture: ResidueTexture,
    pub(crate) mask: Option<Handle<Image>>,
    residue: Residue,
    seed: u64,
    glass_size_m: Vec2,
    /// Scratch for the frame's stroke segments.
    pub(crate) segments: Vec<SweepSegment>,
    /// Texels swept since the sources last looked (their PSFs are stale).
    pub(crate) dirty: Vec<TexelRect>,
    /// Warnings already logged (each once).
    pub(crate) warned: bevy::platform::collections::HashSet<String>,
    /// Where the residue's texels are current.
    texels: Texels,
}

/// Where a mask's texels hold the residue.
#[derive(Clone, Debug)]
enum Texels {
    /// Nowhere yet: the texture and the image read clean glass (a mask
    /// made for the GPU, before its first evaluation there), or the blades
    /// changed while the GPU made them.
    Nowhere,
    /// The CPU's texture and the image's data; the render world's copy
    /// follows them through the changed rectangles.
    Cpu,
    /// The render world's texture alone: the GPU makes them from this
    /// state, and the CPU texture's texels are behind the wipers.
    Gpu(GpuMaskState),
}

/// The blades a residue is made with until [`crate::Wiper`]s say
/// otherwise: the driver's and the tandem passenger's.
pub(crate) fn default_arms() -> [WiperArm; 2] {
    [WiperSystem::driver_arm(), WiperSystem::passenger_tandem_arm()]
}

/// Set (in both worlds: one shared flag) when the render world's mask pass
/// failed on this device; the masks are then made on the CPU again.
#[derive(Resource, Clone, Default)]
pub(crate) struct GpuMaskFailed(Arc<std::sync::atomic::AtomicBool>);

impl GpuMaskFailed {
    pub(crate) fn get(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }

    pub(crate) fn set(&self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// What the render world's mask pass evaluates: the texture's layout
/// (remade when a stroke starts or ends, or the texture is remade) and
/// where the stroke in progress has reached this frame.
#[derive(Clone, Debug)]
pub(crate) struct GpuMaskState {
    pub layout: Arc<TextureLayout>,
    pub pass: Option<TexturePass>,
}

/// Streaks clean glass as `Residue::NightAfterRain` describes: 20 s of
/// low-speed wiping on wet glass, then parked.
fn prestreak(system: &mut WiperSystem) -> Result<(), String> {
    system.set_mode(WiperMode::Low).map_err(|e| e.to_string())?;
    system.advance(20.0);
    system.set_mode(WiperMode::Off).map_err(|e| e.to_string())?;
    system.advance(2.0);
    Ok(())
}

impl WindshieldResidue {
    /// Rectangles the wipers swept that the sources' PSFs have not been
    /// checked against yet (drained every frame glare is on, dropped while
    /// it is off).
    pub fn pending_swept_rects(&self) -> usize {
        self.dirty.len()
    }

    /// The residue for validated `settings`, with the default blade pair
    /// until [`crate::Wiper`]s say otherwise. Where the GPU will make the
    /// texels (`on_gpu`), the CPU evaluates none: the texture and the image
    /// read clean glass until the GPU's first evaluation of the whole mask.
    pub(crate) fn new(settings: &Windshield, on_gpu: bool, images: Option<&mut Assets<Image>>) -> Result<Self, String> {
        let arms = default_arms().to_vec();
        let (residue, seed, glass_size_m) = (settings.residue, settings.seed, settings.glass_size_m);
        let wipers = wiper_system(residue, seed, glass_size_m, &arms)?;
        let (w, h) = (settings.mask_size.x as usize, settings.mask_size.y as usize);
        let (texture, texels) = if on_gpu {
            (ResidueTexture::try_unevaluated(&wipers, w, h), Texels::Nowhere)
        } else {
            (ResidueTexture::try_new(&wipers, w, h), Texels::Cpu)
        };
        let texture = texture.map_err(|e| format!("Windshield.mask_size: {e}"))?;
        let mask = images.map(|images| images.add(mask_image(&texture)));
        Ok(Self {
            wipers,
            // The blades it was made with: an app that spawns this very
            // pair (what the examples and the README do) rebuilds nothing.
            arms,
            rejected_arms: Vec::new(),
            texture,
            mask,
            residue,
            seed,
            glass_size_m,
            segments: Vec::new(),
            dirty: Vec::new(),
            warned: Default::default(),
            texels,
        })
    }

    /// Whether `settings` describe this residue (else it is rebuilt).
    pub(crate) fn matches(&self, settings: &Windshield) -> bool {
        (self.residue, self.seed, self.glass_size_m.to_array().map(f32::to_bits))
            == (settings.residue, settings.seed, settings.glass_size_m.to_array().map(f32::to_bits))
    }

    /// Replaces the blades (keeping the mask image handle); every source's
    /// PSF is then stale. Where the CPU makes the texels the whole texture
    /// and image are re-evaluated now (the texels written are returned);
    /// else whoever makes them next evaluates the whole mask
    /// ([`WindshieldResidue::make_mask_on`]).
    pub(crate) fn rebuild_with_arms(
        &mut self,
        arms: &[WiperArm],
        images: Option<&mut Assets<Image>>,
    ) -> Result<usize, String> {
        self.wipers = wiper_system(self.residue, self.seed, self.glass_size_m, arms)?;
        self.arms = arms.to_vec();
        let (w, h) = (self.texture.width(), self.texture.height());
        if !matches!(self.texels, Texels::Cpu) {
            // Reported as the whole glass swept when it is evaluated.
            self.leave_unevaluated(w, h);
            return Ok(0);
        }
        let written = self.rewrite_texture(UVec2::new(w as u32, h as u32), images);
        // The residue itself changed everywhere: every PSF is stale.
        self.dirty.push(TexelRect { x0: 0, y0: 0, x1: w, y1: h });
        Ok(written)
    }

    /// Remakes the texture and the image at `size` texels (a validated
    /// `mask_size`): evaluated on the CPU, or (`on_gpu`) left for the GPU
    /// to evaluate whole, the new image reading clean glass until then.
    pub(crate) fn resize_texture(&mut self, size: UVec2, on_gpu: bool, images: Option<&mut Assets<Image>>) {
        if !on_gpu {
            self.rewrite_texture(size, images);
            self.texels = Texels::Cpu;
            return;
        }
        if !self.leave_unevaluated(size.x as usize, size.y as usize) {
            return;
        }
        if let Some(images) = images {
            if let Some(old) = self.mask.take() {
                images.remove(&old);
            }
            self.mask = Some(images.add(mask_image(&self.texture)));
        }
    }

    /// A texture of `w`×`h` texels for the current blades, none evaluated,
    /// for whoever makes the texels next; false (the old texture kept) if
    /// the size is refused, which validated settings never are.
    fn leave_unevaluated(&mut self, w: usize, h: usize) -> bool {
        match ResidueTexture::try_unevaluated(&self.wipers, w, h) {
            Ok(texture) => {
                self.texture = texture;
                self.texels = Texels::Nowhere;
                true
            }
            Err(e) => {
                warn!("windshield mask not remade: {e}");
                false
            }
        }
    }

    /// Re-evaluates the whole texture at `size` texels (a validated
    /// `mask_size`) into the image, recreating the image if its size
    /// changed (Bevy uploads a new image whole). Returns the texels
    /// written. PSFs do not depend on the texture and stay cached.
    pub(crate) fn rewrite_texture(&mut self, size: UVec2, images: Option<&mut Assets<Image>>) -> usize {
        let (w, h) = (size.x as usize, size.y as usize);
        if (w, h) != (self.texture.width(), self.texture.height()) {
            match ResidueTexture::try_new(&self.wipers, w, h) {
                Ok(texture) => self.texture = texture,
                Err(e) => {
                    // Validated before: keep the old texture rather than fail.
                    warn!("windshield mask not resized: {e}");
                    return 0;
                }
            }
        } else {
            self.texture.recompute_full(&self.wipers);
        }
        let all = TexelRect { x0: 0, y0: 0, x1: w, y1: h };
        if let Some(images) = images {
            let same_size = self
                .mask
                .as_ref()
                .and_then(|m| images.get(m))
                .is_some_and(|image| image.width() as usize == w && image.height() as usize == h);
            if same_size {
                // Untracked, as in `apply_segments`: the one caller with an
                // unchanged size reports the whole glass as swept, and the
                // render world copies it.
                if let Some(image) = self.mask.as_ref().and_then(|m| images.get_mut_untracked(m)) {
                    write_rects(image, &self.texture, &[all]);
                }
            } else {
                if let Some(old) = self.mask.take() {
                    images.remove(&old);
                }
                self.mask = Some(images.add(mask_image(&self.texture)));
            }
        }
        w * h
    }

    /// Applies swept segments to the texture and the image; returns the
    /// number of texels written.
    pub(crate) fn apply_segments(&mut self, segments: &[SweepSegment], images: Option<&mut Assets<Image>>) -> usize {
        if self.gpu_mask().is_some() {
            // The GPU evaluates these rectangles; the CPU evaluates none.
            let rects = self.texture.swept_rects(&self.wipers, segments);
            let written = rects.iter().map(|r| r.area()).sum();
            self.dirty.extend(rects);
            return written;
        }
        let rects = self.texture.apply(&self.wipers, segments);
        let written = rects.iter().map(|r| r.area()).sum();
        // Untracked: a change event would make Bevy re-extract and upload
        // the whole image; the render world copies these rectangles only
        // (they reach it through `MaskChanges`).
        if let (Some(images), Some(handle)) = (images, &self.mask)
            && let Some(image) = images.get_mut_untracked(handle)
        {
            write_rects(image, &self.texture, &rects);
        }
        self.dirty.extend(rects);
        written
    }

    /// Makes the mask's texels on the GPU (`on_gpu`) or on the CPU from
    /// now on, bringing the GPU's layout up to date with the wipers. Back on
    /// the CPU, its texture (behind the wipers while the GPU made the
    /// texels) is evaluated whole once, and the whole glass reported
    /// written; so is a mask no one has evaluated yet, on whichever side
    /// (the whole glass then reads as swept, and every PSF as stale: a
    /// new mask's, new blades', or a resized GPU mask's). Returns the
    /// texels written.
    pub(crate) fn make_mask_on(&mut self, on_gpu: bool, images: Option<&mut Assets<Image>>) -> usize {
        let all = TexelRect { x0: 0, y0: 0, x1: self.texture.width(), y1: self.texture.height() };
        if !on_gpu {
            if matches!(self.texels, Texels::Cpu) {
                return 0;
            }
            let size = UVec2::new(self.texture.width() as u32, self.texture.height() as u32);
            let written = self.rewrite_texture(size, images);
            self.texels = Texels::Cpu;
            self.dirty.push(all);
            return written;
        }
        let key = TextureLayout::key_of(&self.wipers);
        let (w, h) = (self.texture.width(), self.texture.height());
        let mut written = 0;
        let layout = match std::mem::replace(&mut self.texels, Texels::Nowhere) {
            // New blades make a new system, and so a new key.
            Texels::Gpu(m) if m.layout.key == key && (m.layout.width, m.layout.height) == (w, h) => m.layout,
            old => {
                // A mask no one has evaluated yet is evaluated whole on the
                // GPU; one the CPU made is the GPU's copy already.
                if matches!(old, Texels::Nowhere) {
                    self.dirty.push(all);
                    written = all.area();
                }
                Arc::new(self.texture.layout(&self.wipers))
            }
        };
        self.texels = Texels::Gpu(GpuMaskState { layout, pass: TextureLayout::pass_of(&self.wipers) });
        written
    }

    /// What the GPU makes the mask's texels from, while it makes them.
    pub(crate) fn gpu_mask(&self) -> Option<&GpuMaskState> {
        match &self.texels {
            Texels::Gpu(state) => Some(state),
            _ => None,
        }
    }

    /// The optics crate's wiper system (stroke history and blades): the
    /// state a PSF's micro patch is evaluated from.
    pub fn wipers(&self) -> &WiperSystem {
        &self.wipers
    }

    /// Current sweep fraction of the blades: 0 parked, 1 at the far end.
    pub fn blade_fraction(&self) -> f32 {
        self.wipers.blade_fraction() as f32
    }

    /// Each wiper's pivot, glass metres, in the order of the
    /// [`crate::Wiper`]s: a blade's residue streaks run along circles about
    /// its pivot, so their diffraction streaks run along the radii.
    pub fn wiper_pivots_m(&self) -> impl Iterator<Item = Vec2> + '_ {
        self.wipers.wipers().iter().map(|w| Vec2::new(w.arm.pivot_m[0] as f32, w.arm.pivot_m[1] as f32))
    }

    /// Each blade's (inner end, tip) now, glass metres, in the order of
    /// the [`crate::Wiper`]s (the default pair when none was added).
    pub fn blades_m(&self) -> impl Iterator<Item = (Vec2, Vec2)> + '_ {
        let s = self.wipers.blade_fraction();
        self.wipers.wipers().iter().map(move |w| {
            let a = w.arm.angle_at(s);
            let dir = Vec2::new(a.cos() as f32, a.sin() as f32);
            let pivot = Vec2::new(w.arm.pivot_m[0] as f32, w.arm.pivot_m[1] as f32);
            (
                pivot + dir * w.arm.blade_inner_m as f32,
                pivot + dir * (w.arm.blade_inner_m + w.arm.blade_length_m) as f32,
            )
        })
    }

    /// Texels spanning `distance_m` of glass along either axis, rounded up
    /// (the finer axis's pitch).
    pub(crate) fn texels_spanning(&self, distance_m: f32) -> usize {
        let pitch =
            (self.glass_size_m.x / self.texture.width() as f32).min(self.glass_size_m.y / self.texture.height() as f32);
        (distance_m / pitch).ceil().clamp(0.0, 1e6) as usize
    }

    /// The texel holding glass point `uv` (metres).
    pub(crate) fn texel_of(&self, uv: Vec2) -> (usize, usize) {
        let (w, h) = (self.texture.width() as f32, self.texture.height() as f32);
        let col = (uv.x / self.glass_size_m.x * w).clamp(0.0, w - 1.0) as usize;
        let row = ((1.0 - uv.y / self.glass_size_m.y) * h).clamp(0.0, h - 1.0) as usize;
        (row, col)
    }
}

fn wiper_system(residue: Residue, seed: u64, glass_size_m: Vec2, arms: &[WiperArm]) -> Result<WiperSystem, String> {
    let size = [glass_size_m.x as f64, glass_size_m.y as f64];
    let mut system = WiperSystem::try_new(arms, size, seed).map_err(|e| e.to_string())?;
    if residue == Residue::NightAfterRain {
        prestreak(&mut system)?;
    }
    Ok(system)
}

fn mask_image(texture: &ResidueTexture) -> Image {
    let size = Extent3d { width: texture.width() as u32, height: texture.height() as u32, depth_or_array_layers: 1 };
    let mut image = Image::new_fill(
        size,
        TextureDimension::D2,
        &1f32.to_le_bytes(),
        TextureFormat::R32Float,
        RenderAssetUsages::MAIN_WORLD | RenderAssetUsages::RENDER_WORLD,
    );
    // Storage too: where the GPU makes the texels (`MaskCompute`), its
    // mask pass writes them into this texture.
    image.texture_descriptor.usage |= TextureUsages::STORAGE_BINDING;
    let all = TexelRect { x0: 0, y0: 0, x1: texture.width(), y1: texture.height() };
    write_rects(&mut image, texture, &[all]);
    image
}

fn write_rects(image: &mut Image, texture: &ResidueTexture, rects: &[TexelRect]) {
    let w = texture.width();
    let Some(data) = image.data.as_mut() else { return };
    let amp = texture.amplitude();
    for r in rects {
        for row in r.y0..r.y1 {
            for col in r.x0..r.x1 {
                let i = row * w + col;
                data[4 * i..4 * i + 4].copy_from_slice(&amp[i].to_le_bytes());
            }
        }
    }
}
