#!/usr/bin/env bash
# Regenerates the pictures under docs/ (PICTURES_PROFILE=dev skips the
# 17-minute release build of Bevy; the pictures are the same).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/bevy_windshield_diffraction-target}"
profile="${PICTURES_PROFILE:-release}"
run() { cargo run --profile "$profile" -q -p windshield_optics --bin windshield-optics -- "$@"; }
run mask --out docs/mask.png
run mask --patch 350,450,6 --samples 512 --out docs/patch.png
run psf --out docs/psf_fresnel.png
run psf --method fraunhofer --out docs/psf_farfield.png
run psf --method fraunhofer --incidence-deg 60 --tilt-axis-deg 90 --out docs/psf_farfield_60deg.png
run psf --method fraunhofer --spectrum 380:780:41 --illuminant led --out docs/psf_spectral_led.png
run psf --method fraunhofer --reach-deg 6.4 --n 256 --out docs/psf_multiscale.png
# Headless frames need a Vulkan adapter (Mesa's lavapipe works: apt-get install mesa-vulkan-drivers).
cargo run --profile "$profile" -q --example headless_glare -- --out docs/headless_glare_on.png
cargo run --profile "$profile" -q --example headless_glare -- --off --out docs/headless_glare_off.png
# The night drive, 1.5 s in, seed 7, at the presets' own resolutions: glare off | on (far field,
# multi-scale to 5°), the field on a plane at 0.7 m (Fresnel, one 1024² window), 16 wavelengths,
# and off | the convolution mode.
drive() { cargo run --profile "$profile" -q --example night_drive -- --headless --frames 1 --start-s 1.5 \
  --size 960x540 "$@"; }
tmp="$(mktemp -d)"
drive --quality interactive --compare --out "$tmp/fraunhofer"
drive --quality interactive --method fresnel --patch 1024 --out "$tmp/fresnel"
drive --quality balanced --spectral 16 --out "$tmp/spectral"
drive --quality interactive --convolution --compare --out "$tmp/convolution"
cp "$tmp/fraunhofer/compare_0000.png" docs/night_drive_compare.png
cp "$tmp/fraunhofer/frame_0000.png" docs/night_drive_fraunhofer.png
cp "$tmp/fresnel/frame_0000.png" docs/night_drive_fresnel.png
cp "$tmp/spectral/frame_0000.png" docs/night_drive_spectral.png
cp "$tmp/convolution/compare_0000.png" docs/night_drive_convolution.png
rm -rf "$tmp"
