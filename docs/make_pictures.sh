#!/usr/bin/env bash
# Regenerates the pictures under docs/ from the command line's defaults.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/bevy_windshield_diffraction-target}"
run() { cargo run --release -q -p windshield_optics --bin windshield-optics -- "$@"; }
run mask --out docs/mask.png
run mask --patch 350,450,6 --samples 512 --out docs/patch.png
run psf --out docs/psf_fresnel.png
run psf --method fraunhofer --out docs/psf_farfield.png
run psf --method fraunhofer --incidence-deg 60 --tilt-axis-deg 90 --out docs/psf_farfield_60deg.png
run psf --method fraunhofer --spectrum 380:780:41 --illuminant led --out docs/psf_spectral_led.png
# Headless frames need a Vulkan adapter (Mesa's lavapipe works: apt-get install mesa-vulkan-drivers).
cargo run --release -q --example headless_glare -- --out docs/headless_glare_on.png
cargo run --release -q --example headless_glare -- --off --out docs/headless_glare_off.png
