//! Renders one headless frame of an oncoming headlight seen through a
//! streaked windshield, with the glare on or off, to a PNG. Runs on any
//! Vulkan adapter, Mesa's lavapipe included.
//!
//! `cargo run --example headless_glare -- [--off] [--out glare.png] [--size 640x360] [--spectral N]`
//! (`Windshield::default()`, or with N wavelengths)

use bevy::asset::RenderAssetUsages;
use bevy::image::{Image, ImageSampler};
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use bevy_windshield_diffraction::Windshield;
use bevy_windshield_diffraction::test_utils::render_headlight_frame;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let glare = !args.iter().any(|a| a == "--off");
    let out =
        args.iter().position(|a| a == "--out").and_then(|i| args.get(i + 1)).cloned().unwrap_or("glare.png".into());
    let (w, h) = args
        .iter()
        .position(|a| a == "--size")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.split_once('x'))
        .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
        .unwrap_or((640u32, 360u32));
    // The defaults: a multi-scale far-field PSF, 6.4° of reach around the source.
    let spectral = args
        .iter()
        .position(|a| a == "--spectral")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(1u32);
    let shield = glare.then(|| Windshield { spectral_samples: spectral, ..Windshield::default() });
    let rgba = match render_headlight_frame(shield, w, h) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let mut image = Image::new(
        Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        TextureDimension::D2,
        rgba,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::MAIN_WORLD,
    );
    image.sampler = ImageSampler::Default;
    match image.try_into_dynamic() {
        Ok(dynamic) => {
            if let Err(e) = dynamic.to_rgb8().save(&out) {
                eprintln!("{out}: {e}");
                std::process::exit(1);
            }
        }
        Err(e) => {
            eprintln!("cannot convert the frame: {e}");
            std::process::exit(1);
        }
    }
    println!("{{\"out\": \"{out}\", \"glare\": {glare}, \"size\": [{w}, {h}]}}");
}
