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
//! [`gpu`], Bevy-free wgpu kernels (public: other engines and tools can use
//! them); then, private, `maths` (pure CPU maths), `main_world` (the
//! components and systems of the main world, whose components are
//! re-exported here) and `render_world`; this file schedules them.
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
mod main_world;
mod maths;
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
pub use main_world::glare_instances::{GLARE_QUAD_DISTANCE_M, GlareInstances, SourceGlare, glare_luminance_nits};
pub use main_world::glass::WindshieldGlass;
pub use main_world::occlusion::{NoGlareOcclusion, OcclusionHistory};
pub use main_world::psf::cache::PsfCache;
pub use main_world::psf::gpu_support::{GpuPsfContext, GpuPsfSupport};
pub use main_world::residue::{MaskChanges, WindshieldMask, WindshieldResidue};
pub use main_world::setup::WindshieldDisabled;
pub use main_world::sources::{SourcePsf, VisibleGlare, VisibleSource, psf_towards};
pub use main_world::wipers::{Wiper, WiperMode};
use main_world::{convolution_glare, glare_instances, psf, setup, sources, wipers};
pub use maths::GlarePsf;
pub use maths::psf_texture::MAX_GLARE_HDR_VALUE;
pub use render_world::glare_pass::{GlarePassReport, GlarePassStats};
pub use settings::{
    EyeGlare, GlareMethod, GlareMode, GlareSource, MaskCompute, PsfCompute, PsfScheduling, Residue, SourceDiscovery,
    SourceSpectrumKind, Windshield,
};
pub use stats::WindshieldStats;

/// `use bevy_windshield_diffraction::prelude::*;`: what an app writes.
pub mod prelude {
    pub use crate::{
        EyeGlare, GlareMethod, GlareMode, GlareSource, MaskChanges, MaskCompute, NoGlareOcclusion, PsfCompute,
        PsfScheduling, Residue, SourceDiscovery, SourceSpectrumKind, VisibleGlare, Windshield,
        WindshieldDiffractionPlugin, WindshieldMask, WindshieldStats, WindshieldSystems, Wiper, WiperMode,
    };
}

/// The plugin's systems, in `PostUpdate` after transform propagation and
/// before visibility checking, in this order. Schedule your own systems around them.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WindshieldSystems {
    /// Validates changed `Windshield`s, creates and frees the per-camera components.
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
        app.register_type::<Windshield>()
            .register_type::<Wiper>()
            .register_type::<GlareSource>()
            .register_type::<NoGlareOcclusion>();
        // The GPU is checked when a render device appears (and again if it
        // is recreated after a loss), before any PSF is started.
        app.add_systems(PreUpdate, psf::gpu_support::detect_gpu);
        // Before the render-world plugins: they share the plugin's work counter.
        stats::register(app);
        app.add_plugins((
            render_world::convolution::ConvolutionPlugin,
            render_world::glare_pass::GlarePassPlugin,
            render_world::mask_upload::MaskUploadPlugin,
            render_world::mask_gpu::MaskGpuPlugin,
        ));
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
                .after(TransformSystems::Propagate),
        )
        .add_systems(
            PostUpdate,
            (
                (stats::reset_stats, setup::setup_windshields, setup::free_removed)
                    .chain()
                    .in_set(WindshieldSystems::Setup),
                wipers::animate_wipers.in_set(WindshieldSystems::AnimateWipers),
                // After the meshes' bounds are up to date: the occlusion test reads them.
                sources::discover_sources
                    .in_set(WindshieldSystems::DiscoverSources)
                    .after(VisibilitySystems::CalculateBounds),
                (psf::compute_psfs, sources::attach_psfs).chain().in_set(WindshieldSystems::ComputePsfs),
                (glare_instances::collect_glare_instances, convolution_glare::sync_convolution_glare)
                    .in_set(WindshieldSystems::Draw),
                stats::publish_stats.in_set(WindshieldSystems::Diagnostics),
            ),
        );
        if app.get_sub_app(bevy::render::RenderApp).is_some() {
            // Only where a render world copies the masks (images exist).
            app.add_systems(
                PostUpdate,
                wipers::rewrite_modified_gpu_masks
                    .after(wipers::animate_wipers)
                    .in_set(WindshieldSystems::AnimateWipers),
            );
        }
    }
}

#[cfg(test)]
mod layout_tests {
    //! The layout's one rule, checked on the source: imports run one way.
    use std::collections::{BTreeMap, BTreeSet};
    use std::path::{Path, PathBuf};

    /// The module path of a source file (`src/main_world/psf/job.rs` →
    /// `main_world::psf::job`; `mod.rs` names its folder).
    fn module_of(src: &Path, file: &Path) -> String {
        let rel = file.strip_prefix(src).unwrap().with_extension("");
        let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
        if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
            parts.pop();
        }
        parts.join("::")
    }

    fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap().flatten() {
            let p = entry.path();
            if p.is_dir() {
                rust_files(&p, out);
            } else if p.extension().is_some_and(|e| e == "rs") {
                out.push(p);
            }
        }
    }

    /// The plugin modules `module` imports (`crate::a::b`, `super::c`),
    /// resolved to the longest known module path, outside its own tests.
    fn imports(module: &str, text: &str, known: &BTreeSet<String>) -> BTreeSet<String> {
        let code = text.split("#[cfg(test)]").next().unwrap_or(text);
        let parent: Vec<&str> = module.split("::").filter(|s| !s.is_empty()).collect();
        let mut found = BTreeSet::new();
        for (prefix, base) in [("crate::", Vec::new()), ("super::", parent[..parent.len().saturating_sub(1)].to_vec())]
        {
            for (i, _) in code.match_indices(prefix) {
                let rest: String = code[i + prefix.len()..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                    .collect();
                let mut path: Vec<String> = base.iter().map(|s| s.to_string()).collect();
                path.extend(rest.split("::").filter(|s| !s.is_empty()).map(String::from));
                // The longest prefix that is a module of this crate.
                while !path.is_empty() && !known.contains(&path.join("::")) {
                    path.pop();
                }
                let target = path.join("::");
                if !target.is_empty() && target != module && !module.starts_with(&format!("{target}::")) {
                    found.insert(target);
                }
            }
        }
        found
    }

    #[test]
    fn no_module_imports_one_that_imports_it_back() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut files = Vec::new();
        rust_files(&src, &mut files);
        let known: BTreeSet<String> = files.iter().map(|f| module_of(&src, f)).collect();
        let graph: BTreeMap<String, BTreeSet<String>> = files
            .iter()
            .map(|f| {
                let m = module_of(&src, f);
                let deps = imports(&m, &std::fs::read_to_string(f).unwrap(), &known);
                (m, deps)
            })
            .collect();
        // lib.rs schedules everything; the rest must form a DAG (a parent's
        // mod.rs may name its children, never the other way round).
        let reach = |from: &str| -> BTreeSet<String> {
            let mut seen = BTreeSet::new();
            let mut stack = vec![from.to_string()];
            while let Some(m) = stack.pop() {
                for d in graph.get(&m).into_iter().flatten() {
                    if seen.insert(d.clone()) {
                        stack.push(d.clone());
                    }
                }
            }
            seen
        };
        for m in graph.keys().filter(|m| !m.is_empty()) {
            assert!(!reach(m).contains(m), "{m} imports a module that imports it back: {:?}", graph[m]);
        }
        // The Bevy-free kernels import nothing of the plugin.
        for (m, deps) in &graph {
            if m.starts_with("gpu") {
                assert!(deps.iter().all(|d| d.starts_with("gpu")), "{m} imports {deps:?}");
                let text = std::fs::read_to_string(src.join(format!("{}.rs", m.replace("::", "/"))))
                    .or_else(|_| std::fs::read_to_string(src.join(format!("{}/mod.rs", m.replace("::", "/")))))
                    .unwrap();
                assert!(!text.contains("use bevy"), "{m} uses Bevy");
            }
        }
        assert!(graph.len() > 20, "found the modules: {:?}", graph.keys());
    }
}
