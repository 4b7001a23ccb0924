#!/usr/bin/env bash
# Times windshield-optics' Fresnel PSF (mask -> intensity, f32) against
# FFTW's complex 2-D FFT of the same size, in one run on one machine.
# Needs: apt-get install -y libfftw3-dev. Output: JSON lines on stdout.
set -euo pipefail
cd "$(dirname "$0")/../.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/bevy_windshield_diffraction-target}"
cargo build --release -q -p windshield_optics --bin windshield-optics
bin="$CARGO_TARGET_DIR/release/windshield-optics"
fftw="$CARGO_TARGET_DIR/fftw_c2c"
gcc -O3 -march=native docs/bench/fftw_c2c.c -o "$fftw" -lfftw3f_threads -lfftw3f -lm -lpthread
echo "# $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
for n in ${SIZES:-256 512 1024 2048}; do
  for t in 1 2; do
    "$fftw" "$n" "$t" "${REPEAT:-30}"
    "$bin" bench --n "$n" --method fresnel --precision f32 --threads "$t" --repeat "${REPEAT:-30}"
  done
done
