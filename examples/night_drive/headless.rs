//! Headless mode: renders the drive into images (no window; any Vulkan
//! adapter, Mesa's lavapipe included) with a fixed time step and the PSFs
//! waited for within each frame, so a seed gives the same frames on every
//! run; writes PNG frames and `summary.json`. With `--compare`, a second
//! app runs the same drive with the glare off in lock step, and each frame
//! is also written as off | on side by side.

use crate::mirror::{MirrorImage, paste_mirror};
use crate::scene::{DriverCamera, RenderTo};
use crate::{Args, NightDrivePlugin};
use bevy::asset::RenderAssetUsages;
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use bevy::render::renderer::RenderAdapterInfo;
use bevy::time::TimeUpdateStrategy;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::test_utils::HeadlessRenderer;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

/// The fixed simulation step, seconds (30 frames per second of drive).
pub const STEP_S: f64 = 1.0 / 30.0;

/// Tags of the mirror's frames: the frame's index with this bit set.
const MIRROR_TAG: u64 = 1 << 62;

/// One run of the drive (glare on, or off for the comparison).
pub struct Run {
    pub renderer: HeadlessRenderer,
    /// Frames read back and not yet written, by index.
    pub arrived: BTreeMap<u64, Vec<u8>>,
    /// The rear-view mirror's image and size (None with `--no-mirror`).
    mirror: Option<(Handle<Image>, UVec2)>,
    /// Its frames read back, by index.
    pub mirrors: BTreeMap<u64, Vec<u8>>,
}

impl Run {
    /// The drive `args` describe, with the glare forced off if `glare` is
    /// false, warmed up (time paused until every shader is in).
    pub fn new(args: &Args, glare: bool) -> Result<Self, String> {
        let mut args = args.clone();
        args.no_glare |= !glare;
        let size = args.size;
        let renderer = HeadlessRenderer::new(size.x, size.y, move |app, target| {
            app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(STEP_S)))
                .insert_resource(PsfScheduling::WithinFrame)
                .insert_resource(RenderTo(target))
                .add_plugins(NightDrivePlugin { args });
        });
        let mut run = Self { renderer, arrived: BTreeMap::new(), mirror: None, mirrors: BTreeMap::new() };
        run.renderer.warm_up()?;
        let world = run.renderer.world();
        run.mirror = world
            .get_resource::<MirrorImage>()
            .and_then(|m| world.resource::<Assets<Image>>().get(&m.0).map(|image| (m.0.clone(), image.size())));
        Ok(run)
    }

    /// Asks for frame `i` of the driver's view and of the mirror.
    pub fn capture(&mut self, i: u64) {
        self.renderer.capture(i);
        if let Some((image, _)) = &self.mirror {
            self.renderer.capture_image(image.clone(), MIRROR_TAG | i);
        }
    }

    fn insert(&mut self, tag: u64, rgba: Vec<u8>) {
        if tag & MIRROR_TAG != 0 {
            self.mirrors.insert(tag & !MIRROR_TAG, rgba);
        } else {
            self.arrived.insert(tag, rgba);
        }
    }

    /// Whether frame `i` and its mirror have arrived.
    fn ready(&self, i: u64) -> bool {
        self.arrived.contains_key(&i) && (self.mirror.is_none() || self.mirrors.contains_key(&i))
    }

    /// Frame `i` as drawn, the mirror pasted in (empty if not arrived).
    fn take(&mut self, i: u64, frame: UVec2) -> Vec<u8> {
        let mut rgba = self.arrived.remove(&i).unwrap_or_default();
        if let (Some((_, size)), Some(mirror)) = (&self.mirror, self.mirrors.remove(&i))
            && rgba.len() == (4 * frame.x * frame.y) as usize
            && mirror.len() == (4 * size.x * size.y) as usize
        {
            paste_mirror(&mut rgba, frame, &mirror, *size);
        }
        rgba
    }

    /// Steps until every asked-for frame has arrived.
    pub fn finish_captures(&mut self) -> Result<(), String> {
        for (tag, rgba) in self.renderer.take_captured()? {
            self.insert(tag, rgba);
        }
        Ok(())
    }

    /// The driver camera's work counters and visible sources this frame.
    pub fn camera_stats(&mut self) -> (WindshieldStats, Vec<Vec2>) {
        let world = self.renderer.world_mut();
        let mut q = world.query_filtered::<(Option<&WindshieldStats>, Option<&VisibleGlare>), With<DriverCamera>>();
        match q.iter(world).next() {
            Some((stats, glare)) => (
                stats.copied().unwrap_or_default(),
                glare
                    .map(|g| g.sources.iter().filter(|s| s.psf.is_some()).map(|s| s.ndc).collect())
                    .unwrap_or_default(),
            ),
            None => (WindshieldStats::default(), Vec::new()),
        }
    }

    fn collect(&mut self) {
        for (tag, rgba) in self.renderer.take_arrived() {
            self.insert(tag, rgba);
        }
    }
}

fn save_png(path: &Path, width: u32, height: u32, rgba: Vec<u8>) -> Result<(), String> {
    let image = Image::new(
        Extent3d { width, height, depth_or_array_layers: 1 },
        TextureDimension::D2,
        rgba,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::MAIN_WORLD,
    );
    let dynamic = image.try_into_dynamic().map_err(|e| format!("cannot convert a frame: {e}"))?;
    // Written beside and renamed: a frame file is whole or absent.
    let tmp = path.with_extension("part.png");
    dynamic.to_rgb8().save(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Off | on, side by side.
pub fn side_by_side(off: &[u8], on: &[u8], width: u32, height: u32) -> Vec<u8> {
    let row = 4 * width as usize;
    let mut out = Vec::with_capacity(2 * off.len());
    for y in 0..height as usize {
        out.extend_from_slice(&off[y * row..(y + 1) * row]);
        out.extend_from_slice(&on[y * row..(y + 1) * row]);
    }
    out
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs the headless drive; returns the summary (also written as JSON).
pub fn run(args: &Args) -> Result<String, String> {
    std::fs::create_dir_all(&args.out).map_err(|e| format!("--out {}: {e}", args.out.display()))?;
    let (w, h) = (args.size.x, args.size.y);
    let mut runs = vec![Run::new(args, !args.no_glare)?];
    if args.compare {
        runs.push(Run::new(args, false)?);
    }
    let warmup = (args.start_s as f64 / STEP_S).round() as u64;
    for _ in 0..warmup {
        for run in &mut runs {
            run.renderer.step()?;
        }
    }
    let mut records = Vec::new();
    let mut written = 0u64;
    let write_ready = |runs: &mut [Run], written: &mut u64| -> Result<(), String> {
        while runs.iter().all(|r| r.ready(*written)) {
            let mut frames: Vec<Vec<u8>> = runs.iter_mut().map(|r| r.take(*written, UVec2::new(w, h))).collect();
            if frames.len() == 2 {
                let pair = side_by_side(&frames[1], &frames[0], w, h);
                save_png(&args.out.join(format!("compare_{written:04}.png")), 2 * w, h, pair)?;
            }
            save_png(&args.out.join(format!("frame_{written:04}.png")), w, h, frames.swap_remove(0))?;
            *written += 1;
        }
        Ok(())
    };
    for i in 0..args.frames as u64 {
        let start = Instant::now();
        for run in &mut runs {
            run.capture(i);
            run.renderer.step()?;
        }
        let wall_ms = start.elapsed().as_secs_f64() * 1e3;
        let (stats, sources) = runs[0].camera_stats();
        records.push(json!({
            "frame": i,
            "time_s": (warmup + i) as f64 * STEP_S,
            "wall_ms": wall_ms,
            "sources_visible": stats.sources_visible,
            "sources_with_psf": sources.len(),
            "sources_culled": stats.sources_culled,
            "sources_occluded": stats.sources_occluded,
            "occlusion_rays": stats.occlusion_rays,
            "occlusion_ms": stats.occlusion_time_s as f64 * 1e3,
            "psfs_started": stats.psfs_started,
            "psfs_completed": stats.psfs_completed,
            "psfs_on_gpu": stats.psfs_on_gpu,
            "ffts_run": stats.ffts_run,
            "psf_cpu_ms": stats.psf_cpu_time_s as f64 * 1e3,
            "psf_wall_ms": stats.psf_wall_time_s as f64 * 1e3,
            "mask_texels_written": stats.mask_texels_written,
            "mask_upload_bytes": stats.mask_upload_bytes,
            "cpu_ms": stats.cpu_time_s as f64 * 1e3,
            "gpu_readbacks": stats.gpu_readbacks,
            "gpu_upload_bytes": stats.gpu_upload_bytes,
            "gpu_dispatches": stats.gpu_dispatches,
        }));
        for run in &mut runs {
            run.collect();
        }
        write_ready(&mut runs, &mut written)?;
    }
    for run in &mut runs {
        run.finish_captures()?;
    }
    write_ready(&mut runs, &mut written)?;
    let adapter = runs[0].renderer.world().get_resource::<RenderAdapterInfo>().map(|a| a.0.name.clone());
    let shield = args.windshield();
    let wall: Vec<f64> = records.iter().filter_map(|r| r["wall_ms"].as_f64()).collect();
    let summary = json!({
        "frames": written,
        "size": [w, h],
        "seed": args.seed,
        "step_s": STEP_S,
        "start_s": warmup as f64 * STEP_S,
        "adapter": adapter,
        "glare": shield.glare,
        "compare": args.compare,
        "method": format!("{:?}", shield.method),
        "patch_resolution": shield.patch_resolution,
        "spectral_samples": shield.spectral_samples,
        "median_wall_ms": median(wall),
        "per_frame": records,
    });
    let text = serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?;
    let path = args.out.join("summary.json");
    let tmp = args.out.join("summary.json.part");
    std::fs::write(&tmp, &text)
        .and_then(|_| std::fs::rename(&tmp, &path))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(format!(
        "{{\"out\": \"{}\", \"frames\": {written}, \"median_wall_ms\": {:.1}}}",
        args.out.display(),
        summary["median_wall_ms"].as_f64().unwrap_or(0.0)
    ))
}

#[cfg(test)]
mod smoke {
    //! CI smoke test (lavapipe): a few headless frames are not blank, the
    //! glare adds light around a headlight on screen, and nothing is NaN.

    use super::*;
    use clap::Parser;

    use bevy_windshield_diffraction::test_utils::luminance_in;

    #[test]
    fn headless_frames_show_the_road_and_glare_around_headlights() {
        if !bevy_windshield_diffraction::test_utils::vulkan_adapter_or_skip() {
            return;
        }
        let args = Args::parse_from(["night_drive", "--headless", "--size", "320x180", "--quality", "interactive"]);
        let (w, h) = (320usize, 180usize);
        let mut on = Run::new(&args, true).unwrap();
        let mut off = Run::new(&args, false).unwrap();
        let mut sources = Vec::new();
        let mut psf_finite = true;
        for i in 0..3u64 {
            for run in [&mut on, &mut off] {
                run.capture(i);
                run.renderer.step().unwrap();
            }
            sources = on.camera_stats().1;
            let world = on.renderer.world_mut();
            let mut q = world.query::<&VisibleGlare>();
            for glare in q.iter(world) {
                for s in &glare.sources {
                    if let Some(psf) = &s.psf {
                        psf_finite &= psf.intensity.iter().all(|v| v.is_finite());
                    }
                }
            }
        }
        for run in [&mut on, &mut off] {
            run.finish_captures().unwrap();
        }
        // The rear-view mirror's camera has no windshield: none of the
        // driver's glare reaches it, so its frames are the same, bit for
        // bit, with the driver's glare on and off. It shows the road behind.
        let (mirror_on, mirror_off) = (&on.mirrors[&2], &off.mirrors[&2]);
        let mirror_lit = mirror_off.chunks(4).filter(|p| p[0] as u32 + p[1] as u32 + p[2] as u32 > 30).count();
        eprintln!("mirror: {mirror_lit} lit pixels of {}", mirror_off.len() / 4);
        assert!(mirror_lit > 0, "the mirror shows the lit road behind");
        assert!(mirror_on == mirror_off, "the driver's glare reaches the mirror camera");
        let on: Vec<_> = std::mem::take(&mut on.arrived).into_iter().collect();
        let off: Vec<_> = std::mem::take(&mut off.arrived).into_iter().collect();
        assert_eq!(on.len(), 3);
        assert!(psf_finite, "every PSF is finite");
        let (last_on, last_off) = (&on[2].1, &off[2].1);
        // Not blank: the lamp-lit road and the lights make a range of values.
        let lit = last_off.chunks(4).filter(|p| p[0] as u32 + p[1] as u32 + p[2] as u32 > 60).count();
        let black = last_off.chunks(4).filter(|p| p[..3] == [0, 0, 0]).count();
        eprintln!("{lit} lit and {black} black pixels of {}", w * h);
        assert!(lit > 50 && black < w * h / 2, "the frame shows the scene");
        assert!(!sources.is_empty(), "an oncoming headlight or lamp is on screen and has a PSF");
        // Around each source with a PSF, the glare frame is brighter.
        let mut gained = 0;
        for ndc in &sources {
            let cx = ((1.0 + ndc.x) / 2.0 * w as f32) as usize;
            let cy = ((1.0 - ndc.y) / 2.0 * h as f32) as usize;
            let r = 10;
            let (x0, y0) = (cx.saturating_sub(r), cy.saturating_sub(r));
            let (x1, y1) = ((cx + r).min(w), (cy + r).min(h));
            let (a, b) = (luminance_in(last_on, w, x0, y0, x1, y1), luminance_in(last_off, w, x0, y0, x1, y1));
            eprintln!("source at ({cx}, {cy}): {b:.0} without glare, {a:.0} with");
            assert!(a >= b, "glare never darkens: {a} < {b}");
            if a > b {
                gained += 1;
            }
        }
        assert!(gained > 0, "the glare adds light around at least one source");
        // A NaN or Inf in the HDR target comes out of tonemapping black; the
        // glare only adds light, so no pixel lit without it is black with it.
        let blackened = last_on
            .chunks(4)
            .zip(last_off.chunks(4))
            .filter(|(a, b)| a[..3] == [0, 0, 0] && b[..3] != [0, 0, 0])
            .count();
        assert_eq!(blackened, 0, "pixels turned black by the glare (NaN/Inf in the HDR frame)");
    }

    /// `--convolution`: the whole frame convolved on the GPU. The camera
    /// carries its kernel, the glare adds light and darkens (in luma) or
    /// blackens no pixel (the composite only adds; a NaN would show black).
    #[test]
    fn convolution_frames_add_glare_and_blacken_nothing() {
        if !bevy_windshield_diffraction::test_utils::vulkan_adapter_or_skip() {
            return;
        }
        let args = Args::parse_from([
            "night_drive",
            "--headless",
            "--size",
            "320x180",
            "--quality",
            "interactive",
            "--convolution",
        ]);
        let mut on = Run::new(&args, true).unwrap();
        let mut off = Run::new(&args, false).unwrap();
        for i in 0..3u64 {
            for run in [&mut on, &mut off] {
                run.renderer.capture(i);
                run.renderer.step().unwrap();
            }
        }
        let world = on.renderer.world_mut();
        let kernels = world.query::<&bevy_windshield_diffraction::ConvolutionGlare>().iter(world).count();
        assert_eq!(kernels, 1, "the driver's camera has its convolution kernel");
        let (a, b) = (on.renderer.take_captured().unwrap(), off.renderer.take_captured().unwrap());
        let (a, b) = (&a[2].1, &b[2].1);
        let (sum_a, sum_b) = (luminance_in(a, 320, 0, 0, 320, 180), luminance_in(b, 320, 0, 0, 320, 180));
        eprintln!("frame luma: {sum_b:.0} without glare, {sum_a:.0} with the convolution");
        assert!(sum_a > sum_b, "the convolution adds light");
        // Per pixel in luma: the tonemapper is not monotone per channel
        // (red glare on a grey pixel can lower its green by a step).
        let luma = |p: &[u8]| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
        for (i, (p, q)) in a.chunks(4).zip(b.chunks(4)).enumerate() {
            assert!(luma(p) >= luma(q) - 1.0, "pixel {i} darkened: {p:?} vs {q:?}");
            assert!(p[..3] != [0, 0, 0] || q[..3] == [0, 0, 0], "pixel {i} blackened (NaN/Inf in the HDR frame)");
        }
    }

    /// A seed and the fixed step give the same frames twice (PSFs waited
    /// for, warm-up with time paused): bit-identical RGBA.
    #[test]
    fn a_seed_gives_the_same_frames_twice() {
        if !bevy_windshield_diffraction::test_utils::vulkan_adapter_or_skip() {
            return;
        }
        let args = Args::parse_from(["night_drive", "--headless", "--size", "160x90", "--quality", "interactive"]);
        let frames = || {
            let mut run = Run::new(&args, true).unwrap();
            for i in 0..2u64 {
                run.renderer.capture(i);
                run.renderer.step().unwrap();
            }
            run.renderer.take_captured().unwrap()
        };
        let (a, b) = (frames(), frames());
        assert_eq!(a.len(), 2);
        assert!(a == b, "two runs of the same seed differ");
    }
}
