//! # bevy_windshield_diffraction
//!
//! Physically based diffraction glare through a dirty, wiper-streaked
//! windshield, for driving simulators built on Bevy. The optics are the
//! crate [`windshield_optics`]; this crate animates the wipers, keeps the
//! windshield's residue mask as an [`Image`], finds the bright sources seen
//! through the glass and computes their PSFs (on the CPU here; the GPU path
//! and the drawing into the HDR frame are the render side).
//!
//! ```no_run
//! use bevy::prelude::*;
//! use bevy_windshield_diffraction::prelude::*;
//! App::new().add_plugins((DefaultPlugins, WindshieldDiffractionPlugin))
//!     .add_systems(Startup, |mut commands: Commands| {
//!         commands.spawn((Camera3d::default(), Windshield::default()));
//!     });
//! ```
//!
//! Only what the scene calls for runs: no [`Windshield`] → no work; parked
//! wipers → no mask writes; no visible source → no PSF work; unchanged
//! patch and incidence → the cached PSF. [`WindshieldStats`] (per camera)
//! and the diagnostics in [`stats`] count the work per frame.

pub mod convolution;
pub mod draw;
pub mod gpu_psf;
pub mod headless;
pub mod psf;
pub mod render;
pub mod settings;
pub mod sources;
pub mod state;
pub mod stats;
pub mod wiper;

pub use windshield_optics;

use bevy::camera::visibility::VisibilitySystems;
use bevy::prelude::*;
use bevy::transform::TransformSystems;
pub use convolution::ConvolutionGlare;
pub use draw::GlareSprite;
pub use gpu_psf::{GpuPsfSupport, PsfCompute};
pub use psf::{GlarePsf, PsfScheduling};
pub use settings::{GlareMethod, GlareMode, GlareSource, Residue, SourceDiscovery, SourceSpectrumKind, Windshield};
pub use sources::{SourcePsf, VisibleGlare, VisibleSource};
pub use state::{MaskChanges, WindshieldMask, WindshieldState};
pub use stats::WindshieldStats;
pub use wiper::{Wiper, WiperMode};

/// `use bevy_windshield_diffraction::prelude::*;`
pub mod prelude {
    pub use crate::{
        GlareMethod, GlareMode, GlareSource, MaskChanges, PsfCompute, PsfScheduling, Residue, SourceDiscovery,
        SourceSpectrumKind, VisibleGlare, Windshield, WindshieldDiffractionPlugin, WindshieldMask, WindshieldStats,
        WindshieldSystems, Wiper, WiperMode,
    };
}

/// The plugin's systems, in `PostUpdate` after transform propagation and
/// before visibility checking, in this order. Schedule your own systems around them.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WindshieldSystems {
    /// Validates changed `Windshield`s, creates and frees per-camera state.
    Setup,
    /// Sweeps the wipers and writes the swept texels into the mask image.
    AnimateWipers,
    /// Finds, culls and classifies glare sources.
    DiscoverSources,
    /// Starts stale PSFs on the async compute pool, collects finished ones.
    ComputePsfs,
    /// Draws each visible source's PSF as an additive quad, or hands the
    /// view's kernel to the render world's convolution.
    Draw,
    /// Publishes the per-frame counters as diagnostics.
    Diagnostics,
}

/// Adds windshield diffraction glare to every camera with a [`Windshield`].
pub struct WindshieldDiffractionPlugin;

impl Plugin for WindshieldDiffractionPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<Windshield>().register_type::<Wiper>().register_type::<GlareSource>();
        // The GPU is checked when a render device appears (and again if it
        // is recreated after a loss), before any PSF is started.
        app.add_systems(PreUpdate, gpu_psf::detect_gpu);
        app.add_plugins(convolution::ConvolutionPlugin);
        stats::register(app);
        app.configure_sets(
            PostUpdate,
            (
                WindshieldSystems::Setup,
                WindshieldSystems::AnimateWipers,
                WindshieldSystems::DiscoverSources,
                WindshieldSystems::ComputePsfs,
                WindshieldSystems::Draw,
                WindshieldSystems::Diagnostics,
            )
                .chain()
                .after(TransformSystems::Propagate)
                // The glare quads are placed from this frame's camera; culled
                // with last frame's transforms, a quad 0.12 m ahead of a
                // camera moving 0.5 m per frame is behind it.
                .before(VisibilitySystems::CheckVisibility),
        )
        .add_systems(
            PostUpdate,
            (
                (stats::reset_stats, setup_windshields, free_removed).chain().in_set(WindshieldSystems::Setup),
                wiper::animate_wipers.in_set(WindshieldSystems::AnimateWipers),
                sources::discover_sources.in_set(WindshieldSystems::DiscoverSources),
                psf::compute_psfs.in_set(WindshieldSystems::ComputePsfs),
                (draw::draw_glare_sprites, convolution::sync_convolution_glare).in_set(WindshieldSystems::Draw),
                stats::publish_stats.in_set(WindshieldSystems::Diagnostics),
            ),
        );
    }
}

/// Marks a windshield whose settings are invalid: it does nothing until
/// they are fixed (the reason was logged once).
#[derive(Component, Debug, Clone, PartialEq, Eq)]
pub struct WindshieldDisabled(pub String);

fn setup_windshields(
    mut commands: Commands,
    mut shields: Query<(Entity, &Windshield, Option<&mut WindshieldState>), Changed<Windshield>>,
    mut images: Option<ResMut<Assets<Image>>>,
) {
    for (entity, settings, state) in &mut shields {
        if let Err(reason) = settings.validate() {
            warn!("windshield {entity} disabled: {reason}");
            if let Some(state) = state
                && let (Some(images), Some(mask)) = (images.as_deref_mut(), &state.mask)
            {
                images.remove(mask);
            }
            commands
                .entity(entity)
                .remove::<(WindshieldState, WindshieldMask, VisibleGlare, WindshieldStats, MaskChanges, draw::GlareSprites)>()
                .remove::<ConvolutionGlare>()
                .insert(WindshieldDisabled(reason));
            continue;
        }
        match state {
            // Only settings that the residue or the texture depend on
            // rebuild the state; the rest just update it (PSFs notice
            // through their settings key).
            Some(mut state) if state.settings.residue_key() == settings.residue_key() => {
                let resized = state.settings.mask_size != settings.mask_size;
                state.settings = settings.clone();
                state.glass = state::glass_of(settings);
                if resized {
                    state.rewrite_texture(images.as_deref_mut());
                    if let Some(mask) = state.mask.clone() {
                        commands.entity(entity).insert(WindshieldMask { image: mask });
                    }
                }
            }
            old => {
                if let (Some(old), Some(images)) = (old, images.as_deref_mut())
                    && let Some(mask) = &old.mask
                {
                    images.remove(mask);
                }
                match WindshieldState::new(settings, images.as_deref_mut()) {
                    Ok(state) => {
                        let mut e = commands.entity(entity);
                        if let Some(mask) = state.mask.clone() {
                            e.insert(WindshieldMask { image: mask });
                        }
                        e.insert((state, VisibleGlare::default(), WindshieldStats::default(), MaskChanges::default()))
                            .remove::<WindshieldDisabled>();
                    }
                    Err(reason) => {
                        warn!("windshield {entity} disabled: {reason}");
                        commands.entity(entity).insert(WindshieldDisabled(reason));
                    }
                }
            }
        }
    }
}

/// Frees the state and the mask image of windshields that were removed.
fn free_removed(
    mut commands: Commands,
    mut removed: RemovedComponents<Windshield>,
    states: Query<&WindshieldState>,
    mut images: Option<ResMut<Assets<Image>>>,
) {
    for entity in removed.read() {
        if let Ok(state) = states.get(entity)
            && let (Some(images), Some(mask)) = (images.as_deref_mut(), &state.mask)
        {
            images.remove(mask);
        }
        if let Ok(mut e) = commands.get_entity(entity) {
            e.remove::<(WindshieldState, WindshieldMask, VisibleGlare, WindshieldStats, MaskChanges, WindshieldDisabled)>();
            e.remove::<(draw::GlareSprites, ConvolutionGlare)>();
        }
    }
}
