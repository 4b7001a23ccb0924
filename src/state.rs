//! The per-windshield state the plugin keeps on the camera: the optics
//! crate's wiper system and residue texture, the mask image, the glass
//! geometry and the per-source PSF cache.

use crate::psf::SourceRecord;
use crate::settings::{Residue, Windshield};
use bevy::asset::RenderAssetUsages;
use bevy::platform::collections::{HashMap, HashSet};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use windshield_optics::glam::DVec3;
use windshield_optics::glass::{GlassIndex, Surface, Windshield as Glass};
use windshield_optics::wiper::texture::{ResidueTexture, TexelRect};
use windshield_optics::wiper::{SweepSegment, WiperArm, WiperMode, WiperSystem};

/// The windshield's residue as an image the user can read: `R32Float`
/// amplitude transmittance in [0, 1], glass UV space (row 0 at the top of
/// the glass), `Windshield::mask_size` texels, updated only where blades pass.
#[derive(Component, Clone, Debug, PartialEq, Eq)]
pub struct WindshieldMask {
    /// The image asset.
    pub image: Handle<Image>,
}

/// The mask texels written this frame, as rectangles (for uploading only
/// what changed; empty on frames the wipers were parked).
#[derive(Component, Clone, Debug, Default, PartialEq, Eq)]
pub struct MaskChanges {
    /// `[min, max)` texel rectangles.
    pub rects: Vec<URect>,
}

/// Internal state of one windshield (on its camera).
#[derive(Component)]
pub struct WindshieldState {
    pub(crate) settings: Windshield,
    pub(crate) wipers: WiperSystem,
    pub(crate) arms: Vec<WiperArm>,
    /// The last blades refused (so they are not rebuilt every frame).
    pub(crate) rejected_arms: Vec<WiperArm>,
    pub(crate) texture: ResidueTexture,
    pub(crate) mask: Option<Handle<Image>>,
    pub(crate) glass: Glass,
    pub(crate) sources: HashMap<Entity, SourceRecord>,
    /// GPU PSF batches running: their sources (in order) and the task.
    pub(crate) batches: Vec<crate::psf::PsfBatch>,
    pub(crate) segments: Vec<SweepSegment>,
    pub(crate) dirty: Vec<TexelRect>,
    pub(crate) warned: HashSet<String>,
}

/// Streaks clean glass as `Residue::NightAfterRain` describes: 20 s of
/// low-speed wiping on wet glass, then parked.
fn prestreak(system: &mut WiperSystem) {
    system.set_mode(WiperMode::Low).expect("valid mode");
    system.advance(20.0);
    system.set_mode(WiperMode::Off).expect("valid mode");
    system.advance(2.0);
}

impl WindshieldState {
    /// Builds the state for validated `settings`.
    pub(crate) fn new(settings: &Windshield, images: Option<&mut Assets<Image>>) -> Result<Self, String> {
        let arms = vec![WiperSystem::driver_arm(), WiperSystem::passenger_tandem_arm()];
        let wipers = Self::wiper_system(settings, &arms)?;
        let texture = ResidueTexture::try_new(&wipers, settings.mask_size.x as usize, settings.mask_size.y as usize)
            .map_err(|e| format!("Windshield.mask_size: {e}"))?;
        let mask = images.map(|images| images.add(mask_image(&texture)));
        Ok(Self {
            settings: settings.clone(),
            wipers,
            arms: Vec::new(),
            rejected_arms: Vec::new(),
            texture,
            mask,
            glass: glass_of(settings),
            sources: HashMap::default(),
            batches: Vec::new(),
            segments: Vec::new(),
            dirty: Vec::new(),
            warned: HashSet::default(),
        })
    }

    fn wiper_system(settings: &Windshield, arms: &[WiperArm]) -> Result<WiperSystem, String> {
        let size = [settings.glass_size_m.x as f64, settings.glass_size_m.y as f64];
        let mut system = WiperSystem::try_new(arms, size, settings.seed).map_err(|e| e.to_string())?;
        if settings.residue == Residue::NightAfterRain {
            prestreak(&mut system);
        }
        Ok(system)
    }

    /// Replaces the blades (keeping the mask image handle) and re-evaluates
    /// the whole texture and image once; every source's PSF is then stale.
    /// Returns the texels written.
    pub(crate) fn rebuild_with_arms(
        &mut self,
        arms: &[WiperArm],
        images: Option<&mut Assets<Image>>,
    ) -> Result<usize, String> {
        let wipers = Self::wiper_system(&self.settings, arms)?;
        self.wipers = wipers;
        self.arms = arms.to_vec();
        let written = self.rewrite_texture(images);
        // The residue itself changed everywhere: every PSF is stale.
        self.dirty.push(TexelRect { x0: 0, y0: 0, x1: self.texture.width(), y1: self.texture.height() });
        Ok(written)
    }

    /// Re-evaluates the whole texture (e.g. for a new `mask_size`) into the
    /// image, recreating the image if its size changed. Returns the texels
    /// written. PSFs do not depend on the texture and stay cached.
    pub(crate) fn rewrite_texture(&mut self, images: Option<&mut Assets<Image>>) -> usize {
        let (w, h) = (self.settings.mask_size.x as usize, self.settings.mask_size.y as usize);
        if (w, h) != (self.texture.width(), self.texture.height()) {
            self.texture = ResidueTexture::try_new(&self.wipers, w, h).expect("validated mask_size");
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
                if let Some(mut image) = self.mask.as_ref().and_then(|m| images.get_mut(m)) {
                    write_rects(&mut image, &self.texture, &[all]);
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
        let rects = self.texture.apply(&self.wipers, segments);
        let written = rects.iter().map(|r| r.area()).sum();
        if let (Some(images), Some(handle)) = (images, &self.mask)
            && let Some(mut image) = images.get_mut(handle)
        {
            write_rects(&mut image, &self.texture, &rects);
        }
        self.dirty.extend(rects);
        written
    }

    /// The settings this state was built or last updated from.
    pub fn settings(&self) -> &Windshield {
        &self.settings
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

    /// The point of the glass's outer surface at glass coordinates `uv`
    /// (metres), in the camera's view space (Bevy's: −z forward), metres:
    /// for drawing blades and frames where the glass is. The eye's ray
    /// through the tangent-plane point, traced to the curved surface; the
    /// tangent-plane point itself where the ray misses the glass.
    pub fn glass_point_in_view(&self, uv: Vec2) -> Vec3 {
        let (e_u, e_v) = tangent_axes(&self.settings);
        let d = uv - self.settings.eye_on_glass_m;
        let p = self.glass.center_m + d.x as f64 * e_u + d.y as f64 * e_v;
        let air = windshield_optics::glass::Air::STANDARD;
        let hit = match self.glass.trace(p.normalize(), windshield_optics::HELIUM_D_M, &air) {
            Ok(Ok(trace)) => trace.outer_hit_m,
            _ => p,
        };
        Vec3::new(hit.x as f32, hit.y as f32, -hit.z as f32)
    }

    /// Glass coordinates (metres) of a point of the glass in the eye frame.
    pub(crate) fn glass_coords(&self, p: DVec3) -> Vec2 {
        let (e_u, e_v) = tangent_axes(&self.settings);
        let offset = p - self.glass.center_m;
        self.settings.eye_on_glass_m + Vec2::new(offset.dot(e_u) as f32, offset.dot(e_v) as f32)
    }

    /// The texel holding glass point `uv` (metres).
    pub(crate) fn texel_of(&self, uv: Vec2) -> (usize, usize) {
        let (w, h) = (self.texture.width() as f32, self.texture.height() as f32);
        let col = (uv.x / self.settings.glass_size_m.x * w).clamp(0.0, w - 1.0) as usize;
        let row = ((1.0 - uv.y / self.settings.glass_size_m.y) * h).clamp(0.0, h - 1.0) as usize;
        (row, col)
    }
}

/// Right and up-the-glass unit vectors at the straight-ahead point.
pub(crate) fn tangent_axes(settings: &Windshield) -> (DVec3, DVec3) {
    let rake = settings.rake_rad as f64;
    (DVec3::X, DVec3::new(0.0, rake.cos(), -rake.sin()))
}

/// The optics crate's glass for the settings (eye frame: +z forward).
pub(crate) fn glass_of(s: &Windshield) -> Glass {
    let rake = s.rake_rad as f64;
    let center_m = DVec3::new(0.0, 0.0, s.distance_m as f64);
    let normal = DVec3::new(0.0, rake.sin(), rake.cos());
    let inner = if s.radius_m.is_finite() {
        let r = s.radius_m as f64;
        Surface::Sphere { center_m: center_m - r * normal, radius_m: r }
    } else {
        Surface::Plane { point_m: center_m, normal }
    };
    let half_extent_m = 0.5 * (s.glass_size_m.x as f64).hypot(s.glass_size_m.y as f64) * 1.5;
    Glass { inner, thickness_m: s.thickness_m as f64, center_m, half_extent_m, glass: GlassIndex::SodaLime }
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
