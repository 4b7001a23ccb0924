//! [`Wiper`]: one blade on a windshield, and the system that sweeps it.

use super::psf::gpu_support::{GpuPsfContext, GpuPsfSupport};
use super::residue::{GpuMaskFailed, MaskChanges, MaskRectUploads, WindshieldResidue};
use crate::settings::{MaskCompute, PsfCompute, Windshield};
use crate::stats::WindshieldStats;
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use windshield_optics::wiper::{WiperArm, WiperMode as OpticsMode, WiperSystem};

/// The wiper switch.
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Default)]
pub enum WiperMode {
    /// Parked (a running cycle finishes first).
    #[default]
    Off,
    /// One slow cycle, then a pause, seconds (1–30).
    Intermittent(f32),
    /// 40 cycles per minute.
    Low,
    /// 65 cycles per minute.
    High,
}

impl WiperMode {
    pub(crate) fn to_optics(self) -> OpticsMode {
        match self {
            Self::Off => OpticsMode::Off,
            Self::Intermittent(p) => OpticsMode::Intermittent { pause_s: p as f64 },
            Self::Low => OpticsMode::Low,
            Self::High => OpticsMode::High,
        }
    }
}

/// One wiper blade on the windshield of camera `windshield`. All blades of
/// one windshield share a motor: its mode is the highest of theirs.
///
/// Geometry in glass coordinates (metres from the glass's bottom-left
/// corner; angles from +u, counter-clockwise, radians).
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component)]
pub struct Wiper {
    /// The camera entity carrying the [`crate::Windshield`].
    pub windshield: Entity,
    /// Pivot, metres (may lie below the glass).
    pub pivot_m: Vec2,
    /// Blade inner radius from the pivot, metres (> 0).
    pub blade_inner_m: f32,
    /// Blade length, metres (0.1–1.2).
    pub blade_length_m: f32,
    /// Parked angle, radians.
    pub park_angle_rad: f32,
    /// Signed sweep, radians (0 < |sweep| ≤ π; + = counter-clockwise).
    pub sweep_rad: f32,
    /// Seed of the blade's defects.
    pub blade_seed: u64,
    /// The switch; change it at run time.
    pub mode: WiperMode,
}

impl Wiper {
    fn from_arm(windshield: Entity, arm: WiperArm) -> Self {
        Self {
            windshield,
            pivot_m: Vec2::new(arm.pivot_m[0] as f32, arm.pivot_m[1] as f32),
            blade_inner_m: arm.blade_inner_m as f32,
            blade_length_m: arm.blade_length_m as f32,
            park_angle_rad: arm.park_angle_rad as f32,
            sweep_rad: arm.sweep_rad as f32,
            blade_seed: arm.blade_seed,
            mode: WiperMode::Off,
        }
    }

    /// The driver's blade of a left-hand-drive car.
    pub fn driver(windshield: Entity) -> Self {
        Self::from_arm(windshield, WiperSystem::driver_arm())
    }

    /// The passenger's blade, tandem with [`Wiper::driver`].
    pub fn passenger(windshield: Entity) -> Self {
        Self::from_arm(windshield, WiperSystem::passenger_tandem_arm())
    }

    /// With the switch at `mode`.
    pub fn with_mode(mut self, mode: WiperMode) -> Self {
        self.mode = mode;
        self
    }

    pub(crate) fn arm(&self) -> WiperArm {
        WiperArm {
            pivot_m: [self.pivot_m.x as f64, self.pivot_m.y as f64],
            blade_inner_m: self.blade_inner_m as f64,
            blade_length_m: self.blade_length_m as f64,
            park_angle_rad: self.park_angle_rad as f64,
            sweep_rad: self.sweep_rad as f64,
            blade_seed: self.blade_seed,
        }
    }
}

fn mode_rank(m: WiperMode) -> u8 {
    match m {
        WiperMode::Off => 0,
        WiperMode::Intermittent(_) => 1,
        WiperMode::Low => 2,
        WiperMode::High => 3,
    }
}

/// What tells whether the GPU can make the masks: the app renders, its
/// device passed the capability check (and what kind it is), and the mask
/// pass has not failed.
#[derive(SystemParam)]
pub(crate) struct GpuMaskDevice<'w> {
    uploads: Option<Res<'w, MaskRectUploads>>,
    context: Option<Res<'w, GpuPsfContext>>,
    support: Option<Res<'w, GpuPsfSupport>>,
    failed: Option<Res<'w, GpuMaskFailed>>,
}

impl GpuMaskDevice<'_> {
    /// Whether the GPU makes the texels of a mask with `settings` and
    /// `wipers` blades ([`MaskCompute`]; `Auto` follows the PSFs).
    pub(crate) fn wants_gpu(&self, settings: &Windshield, wipers: usize) -> bool {
        let pass_ready =
            self.uploads.is_some() && self.context.is_some() && self.failed.as_ref().is_some_and(|f| !f.get());
        let hardware = self.support.as_ref().is_some_and(|s| !s.software);
        pass_ready
            && wipers <= crate::gpu::residue::MAX_WIPERS
            && match settings.mask_compute {
                MaskCompute::Cpu => false,
                MaskCompute::Gpu => true,
                MaskCompute::Auto => match settings.psf_compute {
                    PsfCompute::Cpu => false,
                    PsfCompute::Gpu => true,
                    PsfCompute::Auto => hardware,
                },
            }
    }
}

/// Advances each windshield's wipers by the frame's time and writes only
/// the swept texels into its mask image. Parked wipers cost nothing.
pub fn animate_wipers(
    time: Res<Time>,
    wipers: Query<(Entity, &Wiper)>,
    mut shields: Query<(Entity, &Windshield, &mut WindshieldResidue, &mut WindshieldStats, &mut MaskChanges)>,
    mut images: Option<ResMut<Assets<Image>>>,
    gpu: GpuMaskDevice,
    work: Res<crate::stats::PluginWork>,
) {
    let _span = work.span();
    let uploads = gpu.uploads.is_some();
    for (shield, settings, mut residue, mut stats, mut changes) in &mut shields {
        if !changes.rects.is_empty() {
            changes.rects.clear();
        }
        let dirty_before = residue.dirty.len();
        // Iterated, not collected: this runs every frame.
        let mine = || wipers.iter().filter(move |(_, w)| w.windshield == shield).map(|(_, w)| w);
        if mine().next().is_some() {
            // Blades changed (added, removed, moved): rebuild the glass from
            // them, once; blades already refused are not retried every frame
            // (building a blade's tables costs tens of milliseconds).
            // At a `Wiper`'s own precision (f32): the pair the residue was
            // made with is then the pair `Wiper::driver` and
            // `Wiper::passenger` spawn, and spawning it rebuilds nothing.
            let same =
                |list: &[WiperArm]| list.iter().map(|a| Wiper::from_arm(shield, *a).arm()).eq(mine().map(Wiper::arm));
            if !same(&residue.arms) && !same(&residue.rejected_arms) {
                let arms: Vec<WiperArm> = mine().map(Wiper::arm).collect();
                match residue.rebuild_with_arms(&arms, images.as_deref_mut()) {
                    Ok(written) => stats.mask_texels_written += written,
                    Err(e) => {
                        warn!("wipers of windshield {shield}: {e}; keeping the previous blades");
                        residue.rejected_arms = arms;
                    }
                }
            }
        }
        // The motor runs at the fastest mode its wipers ask for; with every
        // `Wiper` despawned it stops (the blades finish their stroke and
        // park), the residue they left staying on the glass.
        let mode = mine().map(|w| w.mode).max_by_key(|m| mode_rank(*m)).unwrap_or(WiperMode::Off);
        if residue.wipers.mode() != mode.to_optics()
            && let Err(e) = residue.wipers.set_mode(mode.to_optics())
            && residue.warned.insert(format!("mode:{e}"))
        {
            warn!("wiper mode of windshield {shield}: {e}; keeping the previous mode");
        }
        let wetness = settings.wetness as f64;
        if residue.wipers.wetness() != wetness {
            // Validated with the settings: an error is unreachable.
            let _ = residue.wipers.set_wetness(wetness);
        }
        let on_gpu = gpu.wants_gpu(settings, residue.wipers.wipers().len())
            && mask_reaches_render_world(&residue, images.as_deref());
        stats.mask_texels_written += residue.make_mask_on(on_gpu, images.as_deref_mut());
        if !(residue.wipers.is_parked() && residue.wipers.mode() == OpticsMode::Off) {
            let mut segments = std::mem::take(&mut residue.segments);
            if residue.wipers.try_advance(time.delta_secs_f64(), &mut segments).is_ok() {
                stats.mask_texels_written += residue.apply_segments(&segments, images.as_deref_mut());
            }
            residue.segments = segments;
        }
        // Everything written this frame, a rebuild's whole glass included,
        // is what the render world copies.
        let rects = residue.dirty[dirty_before..]
            .iter()
            .map(|r| URect::new(r.x0 as u32, r.y0 as u32, r.x1 as u32, r.y1 as u32));
        changes.rects.extend(rects);
        // The GPU's layout brought to where the blades are now.
        residue.make_mask_on(on_gpu, None);
        changes.on_gpu = residue.gpu_mask().is_some();
        if !changes.on_gpu && uploads && mask_reaches_render_world(&residue, images.as_deref()) {
            let texels: u32 = changes.rects.iter().map(|r| r.width() * r.height()).sum();
            stats.mask_upload_bytes += texels as usize * MASK_TEXEL_BYTES;
            stats.gpu_upload_bytes += texels as usize * MASK_TEXEL_BYTES;
        }
    }
}

/// Bytes of one mask texel (`R32Float`).
const MASK_TEXEL_BYTES: usize = 4;

/// Where the GPU makes a mask, an app that changed its image (a mutable
/// borrow is enough) has Bevy upload the image's data, which the wipers
/// left behind; when the change event arrives (the next frame) the whole
/// mask is evaluated on the GPU again, after Bevy's upload. The PSFs stay:
/// the residue did not change.
pub(crate) fn rewrite_modified_gpu_masks(
    mut events: MessageReader<AssetEvent<Image>>,
    mut shields: Query<(&WindshieldResidue, &mut MaskChanges, &mut WindshieldStats)>,
) {
    for event in events.read() {
        let AssetEvent::Modified { id } = event else { continue };
        for (residue, mut changes, mut stats) in &mut shields {
            if residue.gpu_mask().is_some() && residue.mask.as_ref().is_some_and(|m| m.id() == *id) {
                let (w, h) = (residue.texture.width() as u32, residue.texture.height() as u32);
                changes.rects.push(URect::new(0, 0, w, h));
                stats.mask_texels_written += (w * h) as usize;
            }
        }
    }
}

/// Whether the render world holds a copy of the mask (the image exists and
/// is meant for it), i.e. whether changed rectangles are copied to the GPU.
fn mask_reaches_render_world(residue: &WindshieldResidue, images: Option<&Assets<Image>>) -> bool {
    let image = residue.mask.as_ref().zip(images).and_then(|(m, images)| images.get(m));
    image.is_some_and(|i| i.asset_usage.contains(bevy::asset::RenderAssetUsages::RENDER_WORLD))
}
