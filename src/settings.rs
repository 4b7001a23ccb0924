//! The user-facing settings: [`Windshield`] on a camera, with `const`
//! presets (the style of Bevy's `Bloom`), [`GlareSource`] on a light, and
//! the [`PsfScheduling`] resource. Every field states its default, range
//! and unit; [`Windshield::validate`] names the first bad field. Nothing
//! here depends on the rest of the plugin.

use bevy::camera::Hdr;
use bevy::prelude::*;

/// Where a windshield's PSF transforms run.
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum PsfCompute {
    /// The GPU when it is a hardware adapter that passed the capability
    /// check, else the CPU (a software adapter such as lavapipe runs the
    /// shaders on the same CPU cores, slower than rustfft).
    #[default]
    Auto,
    /// Always the CPU.
    Cpu,
    /// The GPU whenever it passed the capability check (software adapters
    /// included), else the CPU.
    Gpu,
}

/// Where the windshield-wide mask image ([`crate::WindshieldMask`]) is
/// made as the wipers move.
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum MaskCompute {
    /// Where the windshield's PSFs are ([`Windshield::psf_compute`]): on
    /// the GPU where they run there, else on the CPU.
    #[default]
    Auto,
    /// On the CPU: the image's data in the main world stays current (what
    /// an app that reads the texels on the CPU needs), and each frame's
    /// changed rectangles are copied to its texture.
    Cpu,
    /// On the GPU wherever the app renders and the device passed the
    /// capability check (software adapters included): each frame's changed
    /// rectangles are evaluated there from the wiper state, so no texel
    /// crosses the bus and the CPU evaluates none, not even when the mask
    /// is made, resized or given new blades (the GPU then evaluates it
    /// whole). The image's data in the main world is then left as it was
    /// (it no longer follows the wipers); for a mask the GPU made from the
    /// start it reads clean glass (1.0).
    Gpu,
}

/// When the CPU PSFs are waited for.
///
/// `Background` (the default) never blocks a frame: a changed source shows
/// its previous PSF until the new one is ready, so what appears depends on
/// the machine's speed. `WithinFrame` waits for every PSF started this
/// frame (still spread over the async pool's threads): frames are then a
/// function of the inputs and the time step only, for recording,
/// regression pictures and tests.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PsfScheduling {
    /// Results are picked up in a later frame when they are done.
    #[default]
    Background,
    /// Results are used in the frame that asked for them.
    WithinFrame,
}

/// How a PSF is computed (see `windshield_optics::Method`).
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum GlareMethod {
    /// Far field: what an eye or camera focused on the distant lamp sees
    /// (the paper's baseline), multi-scale out to `glare_reach_rad`.
    #[default]
    Fraunhofer,
    /// The field on a plane at `distance_m` (a screen, or a sensor not
    /// focused on the lamp): the single-FFT Fresnel transform (angular
    /// spectrum below its limit), one window. A different model from the
    /// far field, not a more accurate one.
    Fresnel,
}

/// How the glare is put into the image.
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum GlareMode {
    /// Each visible source's own PSF at its screen position (shift-variant:
    /// every source its own patch and incidence), drawn as additive quads
    /// in the transparent pass. Cost grows with the sources; cheap for a few
    /// headlights.
    #[default]
    PerSource,
    /// One PSF, that of the glass at the view's centre, convolved with the
    /// whole HDR frame by FFT on the GPU before bloom and tonemapping
    /// (the render world's convolution pass): every bright pixel glares, extended ones
    /// (wet-road reflections, lit signs) and occluded lamps included, at a
    /// cost that does not grow with the sources; shift-invariant.
    Convolution,
}

/// What the glass carries before any [`crate::Wiper`] moves.
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Residue {
    /// Clean glass: no glare until wipers streak it.
    Clean,
    /// The streaks 20 s of tandem wipers left on wet glass.
    #[default]
    NightAfterRain,
}

/// Which scene lights are glare sources without a [`crate::GlareSource`] marker.
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SourceDiscovery {
    /// Point and spot lights above `source_threshold_lm`.
    Lights,
    /// Emissive materials above `emissive_threshold_nits`.
    Emissive,
    /// Both.
    #[default]
    LightsAndEmissive,
    /// Only entities marked with `GlareSource`.
    MarkedOnly,
}

/// Diffraction glare through this camera's windshield. Requires [`Hdr`].
///
/// Frame: the eye at the camera; the glass straight ahead at `distance_m`,
/// raked back by `rake_rad` from vertical, curved with inner radius
/// `radius_m` (infinite = flat).
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default, Clone)]
#[require(Hdr)]
pub struct Windshield {
    /// Inner radius of curvature, metres. Default 4.0; 0.3–1000, or
    /// `f32::INFINITY` for flat glass.
    pub radius_m: f32,
    /// Rake of the glass from vertical, radians. Default 60° (1.047); 0–80°.
    pub rake_rad: f32,
    /// Eye (or camera) to glass straight ahead, metres. Default 0.7;
    /// 0.02–3 (a camera sits a few centimetres behind the glass).
    pub distance_m: f32,
    /// Glass thickness, metres. Default 5 mm; 0.5–20 mm.
    pub thickness_m: f32,
    /// Glass size (width, height), metres. Default 1.4 × 0.75; each 0.1–5.
    pub glass_size_m: Vec2,
    /// Where the straight-ahead line of sight meets the glass, in glass
    /// coordinates (from its bottom-left corner), metres. Default (0.35, 0.45).
    pub eye_on_glass_m: Vec2,
    /// Air temperature, °C. Default 15; −40–60.
    pub air_temperature_c: f32,
    /// Air pressure, Pa. Default 101 325; 50 000–110 000.
    pub air_pressure_pa: f32,
    /// Partial pressure of water vapour in the air, Pa (humidity). Default
    /// 0; 0–10 000.
    pub air_water_vapour_pa: f32,
    /// Entrance-pupil diameter, metres: 6 mm for a dark-adapted eye,
    /// 2–4 mm for a car camera. Default 6 mm; 0.5–10 mm.
    pub pupil_diameter_m: f32,
    /// Whether glare is made at all. Off, no source is looked for and no
    /// PSF computed, while the wipers keep sweeping and writing the mask.
    /// Default true.
    pub glare: bool,
    /// PSF method. Default `Fraunhofer`.
    pub method: GlareMethod,
    /// Wavelengths over 380–780 nm; 1 = monochrome at the helium d-line.
    /// Default 1; 1–64.
    pub spectral_samples: u32,
    /// Trace the glass's refraction and foreshortening (incidence stretch).
    /// Default true; off costs nothing.
    pub refraction: bool,
    /// How glare enters the frame. Default `PerSource`.
    pub glare_mode: GlareMode,
    /// Where the PSF transforms run. Default `Auto` (a hardware GPU that
    /// passed the capability check, else the CPU). The GPU runs single-FFT
    /// transforms up to 2048², monochrome or spectral far field (rescaled
    /// and summed there), for single-window PSFs (`glare_reach_rad` 0);
    /// multi-scale PSFs (the default) and spectral Fresnel run on the CPU.
    pub psf_compute: PsfCompute,
    /// Largest FFT side of [`GlareMode::Convolution`]; the frame is
    /// convolved at the finest power-of-two downsampling (1, 2, 4 … 16
    /// texels a cell) whose grid, with the kernel's reach, fits it.
    /// Default 1024 (1280×720 at half resolution); power of two, 64–2048.
    pub convolution_max_n: u32,
    /// Luminance below which a pixel makes no glare in
    /// [`GlareMode::Convolution`], nits (the excess above it glares). Default
    /// 0: all light scatters, as it does through real glass; it costs the
    /// same at any threshold. ≥ 0.
    pub convolution_threshold_nits: f32,
    /// Samples per side of a source's patch (power of two). Default 256;
    /// 64–2048. With a reach, the side of the drawn glare's grid, and twice
    /// that of the multi-scale PSF's whole-pupil level.
    pub patch_resolution: u32,
    /// Half-width of the glare drawn around each source, radians, for
    /// monochrome far-field PSFs: computed multi-scale
    /// (`windshield_optics::multiscale`: the whole pupil for the core, rows
    /// along the streaks at the reach's pitch beyond), drawn untapered out to
    /// it. Default 6.4° (0.1117): the built-in residue scatters 99.5 % of
    /// its light beyond 0.1° within 2.2°, 99.9 % within 3.3°, and at 6.4° its
    /// glare has fallen to about 10⁻⁶ of its level at 0.2° (azimuthal mean;
    /// along the streak the light falls far more slowly: a source whose
    /// drawn streak is still brighter than one 8-bit step there gets this
    /// reach doubled, up to 20°, its grid with it; docs/ACCURACY.md). 0: the single-window PSF of
    /// `patch_resolution`² samples, reaching ±λN/(2D) and tapered (what the
    /// GPU transforms, and every spectral or Fresnel PSF uses). 0, or
    /// 0.1°–20°.
    pub glare_reach_rad: f32,
    /// Whether each band of glare angles is taken from the glass its light
    /// leaves, `distance_m`·θ from the pupil's footprint (the exact model of
    /// an eye or camera focused on the distant lamp), instead of from the
    /// footprint alone (the same on average for residue that looks alike
    /// across centimetres; about 1.9× the cost). Multi-scale PSFs only.
    /// Default false.
    pub focused_observer: bool,
    /// Whether the clean pupil's own diffraction (the Airy pattern of its
    /// hard edge) is drawn as glare: a camera's aperture is part of what it
    /// records; an eye's pupil is part of the eye's own straylight
    /// ([`Windshield::eye_glare`]). Multi-scale PSFs only. Default false.
    pub pupil_diffraction: bool,
    /// The observer's own glare, added to the glass's on the same grid: a
    /// display cannot make the viewer's eye glare as a real headlight does,
    /// so a simulator that wants it must draw it. Multi-scale PSFs only.
    /// Default None.
    pub eye_glare: Option<EyeGlare>,
    /// Residue before any wiper moves. Default `NightAfterRain`.
    pub residue: Residue,
    /// Wetness of the glass for the next wiper strokes, 0 (dry) to 1
    /// (running water): wetter glass gets more residue deposited and less
    /// removed per pass (`windshield_optics::wiper::motion::pass_coefficients`).
    /// Default 1; 0–1. Changing it leaves the residue already there.
    pub wetness: f32,
    /// Seed of the residue pattern. Default 1.
    pub seed: u64,
    /// Size of the windshield-wide mask texture, texels. Default 1024 × 512;
    /// each 2–8192.
    pub mask_size: UVec2,
    /// Where the mask image's texels are made as the wipers move. Default
    /// `Auto` (where the PSFs are).
    pub mask_compute: MaskCompute,
    /// Which lights count as sources. Default `LightsAndEmissive`.
    pub discovery: SourceDiscovery,
    /// Smallest point/spot light intensity that makes glare, lumens.
    /// Default 400; ≥ 0.
    pub source_threshold_lm: f32,
    /// Smallest emissive luminance that makes glare, nits. Default 1000; ≥ 0.
    pub emissive_threshold_nits: f32,
    /// A source's PSF is recomputed when its incidence moves by more than
    /// this, radians. Default 0.5° (0.0087); 0–0.2.
    pub incidence_tolerance_rad: f32,
    /// A source's PSF is recomputed when its point on the glass moves by
    /// more than this many pupil diameters. Default 0.25 (1.5 mm for the
    /// eye's 6 mm); 0–4. `windshield-optics accuracy` measures what each
    /// tolerance costs in error against how often a moving source then
    /// needs a new PSF.
    pub glass_tolerance_pupils: f32,
    /// Rays cast from the eye over each light's disc to find how much of it
    /// the scene's opaque meshes hide; its glare is dimmed by the hidden
    /// share. Default 8; 0 (no occlusion test) to 64.
    pub occlusion_samples: u32,
    /// Time constant of the glare's fade as its light is hidden or shown,
    /// seconds: the visible share moves `1 − e^{−Δt/τ}` of the way to the
    /// new value each frame. Default 0.05; 0 (at once) to 2.
    pub occlusion_fade_s: f32,
}

impl Windshield {
    /// Streaked glass after rain, far field, monochrome: the default.
    pub const NIGHT_AFTER_RAIN: Self = Self {
        radius_m: 4.0,
        rake_rad: std::f32::consts::FRAC_PI_3,
        distance_m: 0.7,
        thickness_m: 5e-3,
        glass_size_m: Vec2::new(1.4, 0.75),
        eye_on_glass_m: Vec2::new(0.35, 0.45),
        air_temperature_c: 15.0,
        air_pressure_pa: 101_325.0,
        air_water_vapour_pa: 0.0,
        pupil_diameter_m: 6e-3,
        glare: true,
        method: GlareMethod::Fraunhofer,
        spectral_samples: 1,
        refraction: true,
        glare_mode: GlareMode::PerSource,
        psf_compute: PsfCompute::Auto,
        convolution_max_n: 1024,
        convolution_threshold_nits: 0.0,
        patch_resolution: 256,
        glare_reach_rad: 0.111_701_07,
        focused_observer: false,
        pupil_diffraction: false,
        eye_glare: None,
        residue: Residue::NightAfterRain,
        wetness: 1.0,
        seed: 1,
        mask_size: UVec2::new(1024, 512),
        mask_compute: MaskCompute::Auto,
        discovery: SourceDiscovery::LightsAndEmissive,
        source_threshold_lm: 400.0,
        emissive_threshold_nits: 1000.0,
        incidence_tolerance_rad: 0.008_726_646,
        glass_tolerance_pupils: 0.25,
        occlusion_samples: 8,
        occlusion_fade_s: 0.05,
    };

    /// Clean glass: glare appears only where wipers streak it.
    pub const CLEAN: Self = Self { residue: Residue::Clean, ..Self::NIGHT_AFTER_RAIN };

    /// "interactive" of docs/ACCURACY.md: the default. Multi-scale far
    /// field out to 6.4°, drawn on 256² (a 128² core, 16 streak rows),
    /// monochrome, every angle from the pupil's footprint.
    pub const INTERACTIVE: Self = Self::NIGHT_AFTER_RAIN;

    /// "balanced" of docs/ACCURACY.md: the interactive glare in colour (8
    /// wavelengths rescaled from one far field).
    pub const BALANCED: Self = Self { spectral_samples: 8, ..Self::NIGHT_AFTER_RAIN };

    /// "reference" of docs/ACCURACY.md: the focused observer (each band of
    /// angles from the glass its light leaves), drawn on 512² (a 256² core),
    /// 16 wavelengths.
    pub const REFERENCE: Self =
        Self { focused_observer: true, patch_resolution: 512, spectral_samples: 16, ..Self::NIGHT_AFTER_RAIN };

    /// The field on a plane at `distance_m` behind the glass (a screen, or a
    /// sensor not focused on the lamp): the single-window Fresnel pattern,
    /// 1024², 64 wavelengths. Not what a focused eye sees (that is the far
    /// field, [`Windshield::REFERENCE`]); its reach is the window's, ±2.9°.
    pub const FIELD_ON_A_PLANE: Self = Self {
        method: GlareMethod::Fresnel,
        spectral_samples: 64,
        patch_resolution: 1024,
        glare_reach_rad: 0.0,
        ..Self::NIGHT_AFTER_RAIN
    };

    /// A driver-assistance camera behind the glass: a 3 mm entrance pupil
    /// 5 cm behind the windshield, its aperture's diffraction recorded, no
    /// eye; each angle from the glass its light leaves.
    pub const ADAS_CAMERA: Self = Self {
        pupil_diameter_m: 3e-3,
        distance_m: 0.05,
        pupil_diffraction: true,
        focused_observer: true,
        ..Self::NIGHT_AFTER_RAIN
    };

    /// Checks every field; the error names the field and its valid range.
    pub fn validate(&self) -> Result<(), String> {
        fn range(name: &str, v: f32, lo: f32, hi: f32, unit: &str) -> Result<(), String> {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(format!("Windshield.{name} = {v} is invalid: must be between {lo} and {hi} {unit}"))
            }
        }
        if !(self.radius_m == f32::INFINITY) {
            range("radius_m", self.radius_m, 0.3, 1000.0, "m (or infinity for flat glass)")?;
        }
        range("rake_rad", self.rake_rad, 0.0, 80f32.to_radians(), "rad (0-80 degrees)")?;
        range("distance_m", self.distance_m, 0.02, 3.0, "m")?;
        range("thickness_m", self.thickness_m, 0.5e-3, 20e-3, "m")?;
        range("glass_size_m.x", self.glass_size_m.x, 0.1, 5.0, "m")?;
        range("glass_size_m.y", self.glass_size_m.y, 0.1, 5.0, "m")?;
        range("eye_on_glass_m.x", self.eye_on_glass_m.x, 0.0, self.glass_size_m.x, "m (inside the glass)")?;
        range("eye_on_glass_m.y", self.eye_on_glass_m.y, 0.0, self.glass_size_m.y, "m (inside the glass)")?;
        range("air_temperature_c", self.air_temperature_c, -40.0, 60.0, "°C")?;
        range("air_pressure_pa", self.air_pressure_pa, 50_000.0, 110_000.0, "Pa")?;
        range("air_water_vapour_pa", self.air_water_vapour_pa, 0.0, 10_000.0, "Pa")?;
        range("pupil_diameter_m", self.pupil_diameter_m, 0.5e-3, 10e-3, "m")?;
        range("wetness", self.wetness, 0.0, 1.0, "(0 dry, 1 running water)")?;
        if !(1..=64).contains(&self.spectral_samples) {
            return Err(format!(
                "Windshield.spectral_samples = {} is invalid: must be between 1 and 64",
                self.spectral_samples
            ));
        }
        if !(64..=2048).contains(&self.patch_resolution) || !self.patch_resolution.is_power_of_two() {
            return Err(format!(
                "Windshield.patch_resolution = {} is invalid: must be a power of two between 64 and 2048",
                self.patch_resolution
            ));
        }
        if !(64..=2048).contains(&self.convolution_max_n) || !self.convolution_max_n.is_power_of_two() {
            return Err(format!(
                "Windshield.convolution_max_n = {} is invalid: must be a power of two between 64 and 2048",
                self.convolution_max_n
            ));
        }
        if self.glare_reach_rad != 0.0 {
            range(
                "glare_reach_rad",
                self.glare_reach_rad,
                0.1f32.to_radians(),
                20f32.to_radians(),
                "rad (0, or 0.1-20 degrees)",
            )?;
        }
        if let Some(eye) = &self.eye_glare {
            range("eye_glare.age_years", eye.age_years, 1.0, 100.0, "years")?;
            range("eye_glare.pigmentation", eye.pigmentation, 0.0, 1.2, "(0 very dark eyes, 1.2 very light)")?;
        }
        range("convolution_threshold_nits", self.convolution_threshold_nits, 0.0, f32::MAX, "nits")?;
        for (name, v) in [("mask_size.x", self.mask_size.x), ("mask_size.y", self.mask_size.y)] {
            if !(2..=8192).contains(&v) {
                return Err(format!("Windshield.{name} = {v} is invalid: must be between 2 and 8192"));
            }
        }
        range("source_threshold_lm", self.source_threshold_lm, 0.0, f32::MAX, "lm")?;
        range("emissive_threshold_nits", self.emissive_threshold_nits, 0.0, f32::MAX, "nits")?;
        range("incidence_tolerance_rad", self.incidence_tolerance_rad, 0.0, 0.2, "rad")?;
        range("glass_tolerance_pupils", self.glass_tolerance_pupils, 0.0, 4.0, "pupil diameters")?;
        if self.occlusion_samples > 64 {
            return Err(format!(
                "Windshield.occlusion_samples = {} is invalid: must be between 0 and 64",
                self.occlusion_samples
            ));
        }
        range("occlusion_fade_s", self.occlusion_fade_s, 0.0, 2.0, "s")?;
        Ok(())
    }

    /// Every field a source's PSF depends on, exactly (compared whole: two
    /// settings that differ in any of them never share a cached PSF).
    pub(crate) fn psf_settings(&self) -> PsfSettings {
        let f = |v: f32| v.to_bits();
        PsfSettings {
            bits: [
                f(self.radius_m),
                f(self.rake_rad),
                f(self.distance_m),
                f(self.thickness_m),
                f(self.air_temperature_c),
                f(self.air_pressure_pa),
                f(self.air_water_vapour_pa),
                f(self.pupil_diameter_m),
                f(self.eye_on_glass_m.x),
                f(self.eye_on_glass_m.y),
                f(self.glass_size_m.x),
                f(self.glass_size_m.y),
                f(self.glare_reach_rad),
            ],
            method: self.method,
            spectral_samples: self.spectral_samples,
            refraction: self.refraction,
            patch_resolution: self.patch_resolution,
            focused_observer: self.focused_observer,
            pupil_diffraction: self.pupil_diffraction,
            eye_glare: self.eye_glare.map(|e| [e.age_years.to_bits(), e.pigmentation.to_bits()]),
        }
    }
}

/// The settings a PSF was computed with, field for field (f32s as bits).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct PsfSettings {
    bits: [u32; 13],
    method: GlareMethod,
    spectral_samples: u32,
    refraction: bool,
    patch_resolution: u32,
    focused_observer: bool,
    pupil_diffraction: bool,
    eye_glare: Option<[u32; 2]>,
}

/// An eye's own glare, the CIE 146:2002 general disability glare function
/// (`windshield_optics::straylight::Eye`): veiling luminance over glare
/// illuminance, sr⁻¹, from 0.1° out.
#[derive(Reflect, Clone, Copy, Debug, PartialEq)]
pub struct EyeGlare {
    /// Age, years. 1–100.
    pub age_years: f32,
    /// Ocular pigmentation: 0 very dark eyes, 0.5 brown, 1 blue-green, 1.2
    /// very light. 0–1.2.
    pub pigmentation: f32,
}

impl EyeGlare {
    /// A 25-year-old with blue-green eyes (log s ≈ 0.87 at 5–10°, as
    /// straylight measurements of normal young eyes report).
    pub const YOUNG: Self = Self { age_years: 25.0, pigmentation: 1.0 };
}

impl Default for Windshield {
    fn default() -> Self {
        Self::NIGHT_AFTER_RAIN
    }
}

/// Marks an entity as a glare source, with optional overrides. Sources
/// without it are found from lights and emissive materials.
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default)]
pub struct GlareSource {
    /// Multiplies the source's intensity. Default 1; ≥ 0 (0: this light
    /// makes no glare, e.g. the own car's headlights).
    pub intensity_scale: f32,
    /// Luminous flux to use instead of the light's, lumens, as Bevy's
    /// `PointLight::intensity` (the glare takes its isotropic intensity
    /// Φ/(4π) candela). None = the light's own, or 1000 lm for a marked
    /// non-light.
    pub intensity_lm: Option<f32>,
    /// The source's spectrum. Default `Halogen`.
    pub spectrum: SourceSpectrumKind,
}

impl Default for GlareSource {
    fn default() -> Self {
        Self { intensity_scale: 1.0, intensity_lm: None, spectrum: SourceSpectrumKind::Halogen }
    }
}

/// A source's spectrum (see `windshield_optics::spectral::SourceSpectrum`).
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SourceSpectrumKind {
    /// CIE illuminant A (halogen headlights, street lamps of old).
    #[default]
    Halogen,
    /// Phosphor-white LED headlights.
    Led,
    /// Equal energy.
    Equal,
}

impl SourceSpectrumKind {
    /// The optics crate's spectrum of this kind.
    pub fn spectrum(self) -> windshield_optics::spectral::SourceSpectrum {
        use windshield_optics::spectral::SourceSpectrum;
        match self {
            Self::Halogen => SourceSpectrum::IlluminantA,
            Self::Led => SourceSpectrum::WhiteLed,
            Self::Equal => SourceSpectrum::EqualEnergy,
        }
    }
}
