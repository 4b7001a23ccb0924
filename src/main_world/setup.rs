//! Per-camera set-up: a changed [`Windshield`] is validated; an invalid one
//! gets [`WindshieldDisabled`] (and a `warn!`) and loses its components; a
//! valid one gets them, rebuilt only as far as the change requires. A
//! removed `Windshield` takes its components and its mask image with it.

use super::convolution_glare::ConvolutionGlare;
use super::glare_instances::GlareInstances;
use super::glass::WindshieldGlass;
use super::occlusion::OcclusionHistory;
use super::psf::cache::PsfCache;
use super::residue::{MaskChanges, WindshieldMask, WindshieldResidue, default_arms};
use super::sources::VisibleGlare;
use super::wipers::GpuMaskDevice;
use crate::maths::glass::GlassGeometry;
use crate::settings::Windshield;
use crate::stats::WindshieldStats;
use bevy::prelude::*;

/// Marks a windshield whose settings are invalid: it does nothing until
/// they are fixed (the reason was logged once).
#[derive(Component, Debug, Clone, PartialEq, Eq)]
pub struct WindshieldDisabled(pub String);

/// Everything the plugin puts on a windshield camera.
type PluginComponents = (
    WindshieldGlass,
    WindshieldResidue,
    PsfCache,
    WindshieldMask,
    VisibleGlare,
    WindshieldStats,
    MaskChanges,
    GlareInstances,
    ConvolutionGlare,
    OcclusionHistory,
);

fn free_mask(residue: Option<&WindshieldResidue>, images: Option<&mut Assets<Image>>) {
    if let (Some(residue), Some(images)) = (residue, images)
        && let Some(mask) = &residue.mask
    {
        images.remove(mask);
    }
}

pub(crate) fn setup_windshields(
    mut commands: Commands,
    mut shields: Query<(Entity, &Windshield, Option<&mut WindshieldResidue>), Changed<Windshield>>,
    mut images: Option<ResMut<Assets<Image>>>,
    gpu: GpuMaskDevice,
    work: Res<crate::stats::PluginWork>,
) {
    let _span = work.span();
    for (entity, settings, residue) in &mut shields {
        if let Err(reason) = settings.validate() {
            warn!("windshield {entity} disabled: {reason}");
            free_mask(residue.as_deref(), images.as_deref_mut());
            commands.entity(entity).try_remove::<PluginComponents>().try_insert(WindshieldDisabled(reason));
            continue;
        }
        let glass = WindshieldGlass(GlassGeometry::new(settings));
        match residue {
            // Only settings that the residue or the texture depend on
            // rebuild it; the rest just update the glass (PSFs notice
            // through their settings key).
            Some(mut residue) if residue.matches(settings) => {
                let size = settings.mask_size;
                let resized = size != UVec2::new(residue.texture.width() as u32, residue.texture.height() as u32);
                let mut e = commands.entity(entity);
                e.try_insert(glass);
                if resized {
                    let on_gpu = gpu.wants_gpu(settings, residue.wipers.wipers().len());
                    residue.resize_texture(size, on_gpu, images.as_deref_mut());
                    if let Some(mask) = residue.mask.clone() {
                        e.try_insert(WindshieldMask { image: mask });
                    }
                }
            }
            old => {
                free_mask(old.as_deref(), images.as_deref_mut());
                // Where the GPU will make the texels, the CPU evaluates none
                // (other blades than the default pair remake the texture
                // anyway).
                let on_gpu = gpu.wants_gpu(settings, default_arms().len());
                match WindshieldResidue::new(settings, on_gpu, images.as_deref_mut()) {
                    Ok(residue) => {
                        let mut e = commands.entity(entity);
                        if let Some(mask) = residue.mask.clone() {
                            e.try_insert(WindshieldMask { image: mask });
                        }
                        e.try_insert((
                            glass,
                            residue,
                            PsfCache::default(),
                            VisibleGlare::default(),
                            WindshieldStats::default(),
                            MaskChanges::default(),
                            OcclusionHistory::default(),
                        ))
                        .try_remove::<WindshieldDisabled>();
                    }
                    Err(reason) => {
                        warn!("windshield {entity} disabled: {reason}");
                        commands.entity(entity).try_insert(WindshieldDisabled(reason));
                    }
                }
            }
        }
    }
}

/// Frees the components and the mask image of windshields that were removed.
pub(crate) fn free_removed(
    mut commands: Commands,
    mut removed: RemovedComponents<Windshield>,
    residues: Query<&WindshieldResidue>,
    mut images: Option<ResMut<Assets<Image>>>,
    work: Res<crate::stats::PluginWork>,
) {
    let _span = work.span();
    for entity in removed.read() {
        free_mask(residues.get(entity).ok(), images.as_deref_mut());
        if let Ok(mut e) = commands.get_entity(entity) {
            e.try_remove::<PluginComponents>().try_remove::<WindshieldDisabled>();
        }
    }
}
