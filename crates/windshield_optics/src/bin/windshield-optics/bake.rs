//! `windshield-optics bake`: a library of the built-in glass's glare PSFs
//! over a grid of glass points, incidences, planes of incidence,
//! wavelengths and presets, for another engine to load, split over the
//! processes of a batch engine (`windshield_optics::batch`).
//!
//! Each item is one monochrome multi-scale far field (what the plugin
//! draws for a source seen through that glass point along that ray),
//! written as `psf-NNNNNN.npy` (float32, N × N, row-major, sr⁻¹ of the
//! incident light, the core left out) or `.exr` (the same values in three
//! equal channels) with its record `psf-NNNNNN.json`. `--verify` writes the run's
//! `index.json`.

use crate::{UserError, with_threads};
use clap::Args;
use serde::Deserialize;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;
use windshield_optics::batch::{self, Shard};
use windshield_optics::glass::oblique::{ObliqueView, foreshorten_glare};
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::wiper::WiperSystem;

#[derive(Args)]
pub struct BakeArgs {
    /// The spec: a JSON file (see docs/BATCH.md), or with --verify the
    /// folder's own copy is used when this is left out.
    #[arg(long)]
    spec: Option<PathBuf>,
    /// Output folder (created): one .npy/.exr and one .json record per PSF,
    /// spec.json, and index.json once the run is complete.
    #[arg(long)]
    out: Option<PathBuf>,
    /// This process's shard, INDEX/COUNT (0 <= INDEX < COUNT): it bakes
    /// the items with item % COUNT == INDEX.
    #[arg(long)]
    shard: Option<String>,
    /// Shards in the run, the index from JOB_COMPLETION_INDEX (Kubernetes
    /// Indexed Job) or SLURM_ARRAY_TASK_ID (Slurm array).
    #[arg(long)]
    shard_count: Option<usize>,
    /// Check the folder: every item present once with its checksum; writes
    /// index.json, or names what is missing (exit 2).
    #[arg(long)]
    verify: Option<PathBuf>,
    /// Worker threads per PSF (0 = all cores). The files do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// The spec file. Unknown keys are refused.
#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct Spec {
    /// The residue: `WiperSystem::night_after_rain(seed)`.
    #[serde(default = "default_seed")]
    seed: u64,
    /// Points on the glass, (u, v) metres from its lower-left corner.
    glass_points_m: Vec<[f64; 2]>,
    /// Angles between the ray and the glass normal, degrees (0–89).
    #[serde(default = "zero_list")]
    incidences_deg: Vec<f64>,
    /// Directions of the plane of incidence in the patch, degrees from +u.
    #[serde(default = "zero_list")]
    planes_of_incidence_deg: Vec<f64>,
    /// Wavelengths, nanometres (380–780).
    wavelengths_nm: Vec<f64>,
    /// Presets by name (interactive, reference, adas_camera) or in full.
    presets: Vec<PresetSpec>,
    /// File format of each PSF: npy or exr.
    #[serde(default = "default_format")]
    format: String,
}

fn default_seed() -> u64 {
    windshield_optics::masks::BUILT_IN_GLASS_SEED
}
fn zero_list() -> Vec<f64> {
    vec![0.0]
}
fn default_format() -> String {
    "npy".into()
}

#[derive(Deserialize, Clone)]
#[serde(untagged)]
enum PresetSpec {
    Named(String),
    Full(Preset),
}

/// The optics of one preset: the plugin's `Windshield` fields that shape a
/// PSF.
#[derive(Deserialize, Clone, serde::Serialize, PartialEq, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct Preset {
    name: String,
    /// Samples per side of the drawn grid (64–2048, a power of two).
    n: usize,
    /// Half-width of the glare, degrees (0.05–20).
    reach_deg: f64,
    /// Entrance pupil diameter, millimetres (1–10).
    pupil_mm: f64,
    /// Eye to glass for the focused observer, metres (0: every angle from
    /// the pupil's footprint; else 0.02–3).
    observer_distance_m: f64,
    /// Keep the clean pupil's own diffraction.
    pupil_diffraction: bool,
}

impl Preset {
    /// The plugin's presets (`Windshield::INTERACTIVE`, `REFERENCE`,
    /// `ADAS_CAMERA`), monochrome.
    pub(crate) fn named(name: &str) -> Option<Self> {
        let reach_deg = 6.4;
        let p = |n, pupil_mm, observer_distance_m, pupil_diffraction| Preset {
            name: name.into(),
            n,
            reach_deg,
            pupil_mm,
            observer_distance_m,
            pupil_diffraction,
        };
        match name {
            "interactive" => Some(p(256, 6.0, 0.0, false)),
            "reference" => Some(p(512, 6.0, 0.7, false)),
            "adas_camera" => Some(p(256, 3.0, 0.05, true)),
            _ => None,
        }
    }
}

impl Preset {
    /// The multi-scale far field this preset draws at `wavelength_m`, as
    /// the plugin sets it up (a core of half the drawn grid, at least 32²).
    pub(crate) fn multiscale(&self, wavelength_m: f64) -> MultiScale {
        MultiScale {
            pupil_m: self.pupil_mm * 1e-3,
            core_n: (self.n / 2).max(32),
            out_n: self.n,
            reach_rad: self.reach_deg.to_radians(),
            wavelength_m,
            observer_distance_m: self.observer_distance_m,
            pupil_diffraction: self.pupil_diffraction,
            ..MultiScale::DEFAULT
        }
    }
}

/// One PSF of the run.
struct Item {
    preset: Preset,
    glass_point_m: [f64; 2],
    incidence_deg: f64,
    plane_deg: f64,
    wavelength_nm: f64,
}

impl Item {
    fn params(&self, spec: &Spec) -> Value {
        json!({
            "preset": self.preset, "seed": spec.seed, "glass_point_m": self.glass_point_m,
            "incidence_deg": self.incidence_deg, "plane_of_incidence_deg": self.plane_deg,
            "wavelength_nm": self.wavelength_nm, "format": spec.format,
        })
    }
}

fn stem(item: usize) -> String {
    format!("psf-{item:06}")
}

fn range(name: String, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), UserError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(UserError(format!("spec: {name} = {v} is invalid: must be between {lo} and {hi} {unit}")))
    }
}

/// Reads and checks a spec; returns it and its items in their fixed order.
fn load_spec(path: &Path) -> Result<(Spec, Vec<Preset>, Vec<Item>), UserError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| UserError(format!("--spec {}: cannot read ({e})", path.display())))?;
    let spec: Spec = serde_json::from_str(&text).map_err(|e| UserError(format!("spec {}: {e}", path.display())))?;
    let glass = [1.4, 0.75];
    let non_empty = |name: &str, len: usize| {
        if len == 0 || len > 10_000 {
            Err(UserError(format!("spec: {name} has {len} entries: must have between 1 and 10000")))
        } else {
            Ok(())
        }
    };
    non_empty("glass_points_m", spec.glass_points_m.len())?;
    non_empty("incidences_deg", spec.incidences_deg.len())?;
    non_empty("planes_of_incidence_deg", spec.planes_of_incidence_deg.len())?;
    non_empty("wavelengths_nm", spec.wavelengths_nm.len())?;
    non_empty("presets", spec.presets.len())?;
    for (i, p) in spec.glass_points_m.iter().enumerate() {
        range(format!("glass_points_m[{i}][0]"), p[0], 0.0, glass[0], "m (the glass is 1.4 m wide)")?;
        range(format!("glass_points_m[{i}][1]"), p[1], 0.0, glass[1], "m (the glass is 0.75 m high)")?;
    }
    for (i, v) in spec.incidences_deg.iter().enumerate() {
        range(format!("incidences_deg[{i}]"), *v, 0.0, 89.0, "degrees")?;
    }
    for (i, v) in spec.planes_of_incidence_deg.iter().enumerate() {
        range(format!("planes_of_incidence_deg[{i}]"), *v, -360.0, 360.0, "degrees")?;
    }
    for (i, v) in spec.wavelengths_nm.iter().enumerate() {
        range(format!("wavelengths_nm[{i}]"), *v, 380.0, 780.0, "nm")?;
    }
    if !matches!(spec.format.as_str(), "npy" | "exr") {
        return Err(UserError(format!("spec: format = {:?} is invalid: must be \"npy\" or \"exr\"", spec.format)));
    }
    let mut presets = Vec::new();
    for (i, p) in spec.presets.iter().enumerate() {
        let p = match p {
            PresetSpec::Named(name) => Preset::named(name).ok_or_else(|| {
                UserError(format!(
                    "spec: presets[{i}] = {name:?} is invalid: must be interactive, reference, adas_camera or a full preset object"
                ))
            })?,
            PresetSpec::Full(p) => p.clone(),
        };
        if !(64..=2048).contains(&p.n) || !p.n.is_power_of_two() {
            return Err(UserError(format!(
                "spec: presets[{i}].n = {} is invalid: must be a power of two between 64 and 2048",
                p.n
            )));
        }
        range(format!("presets[{i}].reach_deg"), p.reach_deg, 0.05, 20.0, "degrees")?;
        range(format!("presets[{i}].pupil_mm"), p.pupil_mm, 1.0, 10.0, "mm")?;
        if p.observer_distance_m != 0.0 {
            range(format!("presets[{i}].observer_distance_m"), p.observer_distance_m, 0.02, 3.0, "m (or 0)")?;
        }
        presets.push(p);
    }
    let mut items = Vec::new();
    for preset in &presets {
        for &glass_point_m in &spec.glass_points_m {
            for &incidence_deg in &spec.incidences_deg {
                for &plane_deg in &spec.planes_of_incidence_deg {
                    for &wavelength_nm in &spec.wavelengths_nm {
                        items.push(Item {
                            preset: preset.clone(),
                            glass_point_m,
                            incidence_deg,
                            plane_deg,
                            wavelength_nm,
                        });
                    }
                }
            }
        }
    }
    if items.len() > 1_000_000 {
        return Err(UserError(format!("spec: {} items is too many: at most 1000000 per run", items.len())));
    }
    Ok((spec, presets, items))
}

/// The spec as the folder keeps it: every preset in full, the defaults
/// filled in, so that the folder alone says what it holds.
fn canonical_spec(spec: &Spec, presets: &[Preset]) -> String {
    serde_json::to_string_pretty(&json!({
        "seed": spec.seed, "glass_points_m": spec.glass_points_m, "incidences_deg": spec.incidences_deg,
        "planes_of_incidence_deg": spec.planes_of_incidence_deg, "wavelengths_nm": spec.wavelengths_nm,
        "presets": presets, "format": spec.format,
    }))
    .expect("a JSON value serialises")
}

/// The PSF of one item: its file's bytes and what it measured.
fn bake_item(glass: &WiperSystem, it: &Item, format: &str) -> Result<(Vec<u8>, Value), UserError> {
    let ms = it.preset.multiscale(it.wavelength_nm * 1e-9);
    let grid = multiscale_psf(glass, it.glass_point_m, &ms).map_err(|e| UserError(format!("spec: {e}")))?;
    let view = ObliqueView { incidence_rad: it.incidence_deg.to_radians(), azimuth_rad: it.plane_deg.to_radians() };
    let (density, pitch) = foreshorten_glare(&grid.psf_sr, grid.n, grid.angular_pitch_rad, view)?;
    let values: Vec<f32> = density.iter().map(|v| *v as f32).collect();
    let bytes = match format {
        "exr" => exr_bytes(grid.n, &values)?,
        _ => windshield_optics::npy::to_bytes(&[grid.n, grid.n], &values),
    };
    let glare: f64 = density.iter().sum::<f64>() * pitch * pitch;
    Ok((
        bytes,
        json!({
            "n": grid.n, "angular_pitch_rad": pitch, "core_fraction": grid.core_fraction,
            "transmitted_fraction": grid.transmitted_fraction, "glare_fraction": glare,
        }),
    ))
}

/// Float EXR bytes: the .npy's values in three equal channels (the image
/// crate's EXR encoder writes RGB), row 0 at the top as in the .npy.
fn exr_bytes(n: usize, values: &[f32]) -> Result<Vec<u8>, UserError> {
    use image::{ImageBuffer, Rgb};
    let img: ImageBuffer<Rgb<f32>, Vec<f32>> = ImageBuffer::from_fn(n as u32, n as u32, |x, y| {
        let v = values[y as usize * n + x as usize];
        Rgb([v, v, v])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    image::DynamicImage::ImageRgb32F(img)
        .write_to(&mut out, image::ImageFormat::OpenExr)
        .map_err(|e| UserError(format!("exr: {e}")))?;
    Ok(out.into_inner())
}

/// What `index.json` says of the whole run besides its items.
fn index_header(canonical: &str, count: usize) -> Value {
    json!({
        "format": "windshield-optics psf library, version 1",
        "spec": serde_json::from_str::<Value>(canonical).expect("canonical spec is JSON"),
        "items_total": count,
        "psf": {
            "layout": "N x N float32, row-major; row index grows with -v (down), column with +u; the centre sample (N/2, N/2) is the view axis",
            "units": "sr^-1 of the light incident on the pupil; the direct image (core) left out: its fraction is result.core_fraction",
            "angle_of_sample": "(column - N/2, row - N/2) x result.angular_pitch_rad, radians from the source",
            "normalisation": "sum x angular_pitch_rad^2 = result.glare_fraction; + core_fraction = result.transmitted_fraction",
            "observer": "the glass's glare alone: no eye or lens straylight",
        },
    })
}

pub fn run(a: BakeArgs) -> Result<String, UserError> {
    if let Some(dir) = &a.verify {
        if a.out.is_some() || a.shard.is_some() || a.shard_count.is_some() {
            return Err(UserError("--verify DIR checks a folder: leave out --out, --shard and --shard-count".into()));
        }
        return verify(dir, a.spec.as_deref());
    }
    let spec_path = a.spec.as_ref().ok_or_else(|| UserError("--spec is required: the bake's JSON spec file".into()))?;
    let out = a.out.as_ref().ok_or_else(|| UserError("--out is required: the folder the PSFs go in".into()))?;
    let shard = Shard::resolve(a.shard.as_deref(), a.shard_count, |k| std::env::var(k).ok())?;
    let (spec, presets, items) = load_spec(spec_path)?;
    std::fs::create_dir_all(out).map_err(|e| UserError(format!("--out {}: cannot create ({e})", out.display())))?;
    let canonical = canonical_spec(&spec, &presets);
    batch::write_or_match(out, "spec.json", &canonical)?;
    let glass = WiperSystem::night_after_rain(spec.seed);
    let start = Instant::now();
    let (mut computed, mut skipped) = (0usize, 0usize);
    for (k, it) in items.iter().enumerate().filter(|(k, _)| shard.owns(*k)) {
        let params = it.params(&spec);
        let name = stem(k);
        if batch::done_record(out, &name, &params).is_some() {
            skipped += 1;
            continue;
        }
        let (bytes, result) = with_threads(a.threads, || bake_item(&glass, it, &spec.format))??;
        batch::write_item(out, &name, k, &params, &[(format!("{name}.{}", spec.format), bytes)], result)?;
        computed += 1;
    }
    let seconds = start.elapsed().as_secs_f64();
    // One process owning every item finishes the run itself.
    let index = if shard.count == 1 {
        let expected: Vec<_> = items.iter().enumerate().map(|(k, it)| (stem(k), it.params(&spec))).collect();
        batch::verify(out, &expected, index_header(&canonical, items.len()))?;
        Some(out.join("index.json").display().to_string())
    } else {
        None
    };
    Ok(json!({
        "items_total": items.len(), "shard": format!("{}/{}", shard.index, shard.count),
        "computed": computed, "skipped_done": skipped, "seconds": seconds,
        "seconds_per_psf": if computed > 0 { seconds / computed as f64 } else { 0.0 },
        "out": out.display().to_string(), "index": index,
    })
    .to_string())
}

/// `--verify DIR`: the folder's spec (or `--spec`, which must match it).
fn verify(dir: &Path, spec_path: Option<&Path>) -> Result<String, UserError> {
    let own = dir.join("spec.json");
    let path = spec_path.unwrap_or(&own);
    let (spec, presets, items) = load_spec(path)?;
    let canonical = canonical_spec(&spec, &presets);
    match std::fs::read_to_string(&own) {
        Ok(t) if t == canonical => {}
        Ok(_) => return Err(UserError(format!("--verify {}: spec.json differs from --spec", dir.display()))),
        Err(_) => {
            return Err(UserError(format!("--verify {}: spec.json is missing (not a bake folder)", dir.display())));
        }
    }
    let expected: Vec<_> = items.iter().enumerate().map(|(k, it)| (stem(k), it.params(&spec))).collect();
    batch::verify(dir, &expected, index_header(&canonical, items.len()))?;
    Ok(json!({ "items_total": items.len(), "verified": items.len(), "index": dir.join("index.json").display().to_string() })
        .to_string())
}
