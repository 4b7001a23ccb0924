//! # bevy_windshield_diffraction
//!
//! Physically based diffraction glare through a dirty, wiper-streaked
//! windshield, for driving simulators built on Bevy. The optics are the
//! crate [`windshield_optics`]; this crate animates the wipers, keeps the
//! windshield's residue mask as an [`Image`], finds the bright sources seen
//! through the glass, computes their PSFs (CPU or GPU) and adds their glare
//! to the HDR frame before bloom and tonemapping.
//!
//! Layout, one way down: [`settings`] (what an app writes) and [`stats`];
//! [`gpu`], Bevy-free wgpu kernels; [`maths`], pure CPU maths; [`main_world`],
//! the components and systems of the main world; the render-world pass;
//! this file, the plugin that schedules them.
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

pub mod gpu;
pub mod main_world;
pub mod maths;
mod render_world;
pub mod settings;
pub mod stats;
#[cfg(feature = "test-utils")]
pub mod test_utils;

pub use windshield_optics;

use bevy::camera::visibility::VisibilitySystems;
use bevy::prelude::*;
use bevy::transform::TransformSystems;
pub use main_world::convolution_glare::ConvolutionGlare;
pub use main_world::glass::WindshieldGlass;
pub use main_world::psf::cache::PsfCache;
pub use main_world::psf::gpu_support::{GpuPsfContext, GpuPsfSupport};
pub use main_world::residue::{MaskChanges, WindshieldMask, WindshieldResidue};
pub use main_world::setup::WindshieldDisabled;
pub use main_world::sources::{GlareSprite, SourcePsf, VisibleGlare, VisibleSource, psf_towards};
pub use main_world::wipers::{Wiper, WiperMode};
use main_world::{convolution_glare, per_source_glare, psf, setup, sources, wipers};
pub use maths::GlarePsf;
pub use settings::{
    GlareMethod, GlareMode, GlareSource, PsfCompute, PsfScheduling, Residue, SourceDiscovery, SourceSpectrumKind,
    Windshield,
};
pub use stats::WindshieldStats;

/// `use bevy_windshield_diffraction::prelude::*;`: what an app writes.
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
        app.add_systems(PreUpdate, psf::gpu_support::detect_gpu);
        app.add_plugins(render_world::convolution::ConvolutionPlugin);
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
                (stats::reset_stats, setup::setup_windshields, setup::free_removed)
                    .chain()
                    .in_set(WindshieldSystems::Setup),
                wipers::animate_wipers.in_set(WindshieldSystems::AnimateWipers),
                sources::discover_sources.in_set(WindshieldSystems::DiscoverSources),
                (psf::compute_psfs, sources::attach_psfs).chain().in_set(WindshieldSystems::ComputePsfs),
                (per_source_glare::draw_glare_sprites, convolution_glare::sync_convolution_glare)
                    .in_set(WindshieldSystems::Draw),
                stats::publish_stats.in_set(WindshieldSystems::Diagnostics),
            ),
        );
    }
}
