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
use bevy_windshield_diffraction::test_utils::{parse_frame_size, render_headlight_frame};
use clap::Parser;

/// One headless frame of an oncoming headlight through a streaked
/// windshield, written as a PNG.
#[derive(Parser)]
struct Args {
    /// Draw the frame without the glare.
    #[arg(long)]
    off: bool,
    /// The PNG written.
    #[arg(long, default_value = "glare.png")]
    out: String,
    /// The frame's size, WxH pixels, each between 16 and 8192.
    #[arg(long, default_value = "640x360", value_parser = parse_frame_size)]
    size: (u32, u32),
    /// Wavelengths the glare is summed over (`Windshield::spectral_samples`,
    /// 1 to 64; 1: monochrome).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64))]
    spectral: u32,
}

fn main() {
    let Args { off, out, size: (w, h), spectral } = Args::parse();
    let glare = !off;
    // The defaults: a multi-scale far-field PSF, 6.4° of reach around the source.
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
