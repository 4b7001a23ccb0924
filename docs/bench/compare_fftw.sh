#!/usr/bin/env bash
# The CPU path's three ratios in one run on one machine, interleaved so that
# a slow spell of a shared machine falls on both sides of each ratio:
#   - windshield-optics' Fresnel PSF (mask -> intensity, f32) against FFTW's
#     complex 2-D FFT of the same size (fftwf, FFTW_MEASURE), one and two
#     threads, the built-in mask held as the amplitude mask it is; and on
#     one thread held as a complex field, as a mask with a phase film is;
#   - the PSF on two threads against one, and FFTW's own two against one;
#   - the 512² micro patch (stored in f32, as the f32 PSF reads it, and in
#     f64) against the 512² Fresnel and far-field PSFs, one thread.
# Needs: apt-get install -y libfftw3-dev. Output: JSON lines on stdout, then
# one summary line per ratio (medians of the rounds' medians).
set -euo pipefail
cd "$(dirname "$0")/../.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/bevy_windshield_diffraction-target}"
cargo build --release -q -p windshield_optics --features cli --bin windshield-optics
bin="$CARGO_TARGET_DIR/release/windshield-optics"
fftw="$CARGO_TARGET_DIR/fftw_c2c"
gcc -O3 -march=native docs/bench/fftw_c2c.c -o "$fftw" -lfftw3f_threads -lfftw3f -lm -lpthread
repeat="${REPEAT:-30}"
log="$(mktemp)"
echo "# $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
for round in $(seq "${ROUNDS:-3}"); do
  for n in ${SIZES:-512 1024 2048}; do
    for t in 1 2; do
      "$fftw" "$n" "$t" "$repeat" | sed "s/^{/{\"round\":$round,\"what\":\"fftw\",/" | tee -a "$log"
      "$bin" bench --what psf --n "$n" --threads "$t" --repeat "$repeat" | sed "s/^{/{\"round\":$round,/" | tee -a "$log"
    done
    # The same mask held as a complex field, as a phase film needs.
    "$bin" bench --what psf --mask complex --n "$n" --threads 1 --repeat "$repeat" | sed "s/^{/{\"round\":$round,\"complex\":1,/" | tee -a "$log"
  done
  "$bin" bench --what patch --n 512 --threads 1 --repeat "$repeat" | sed "s/^{/{\"round\":$round,/" | tee -a "$log"
  "$bin" bench --what patch --precision f64 --n 512 --threads 1 --repeat "$repeat" | sed "s/^{/{\"round\":$round,\"f64\":1,/" | tee -a "$log"
  # The patch is a complex field (its film's phase): its PSF is the complex field's.
  "$bin" bench --what psf --mask complex --method fraunhofer --n 512 --threads 1 --repeat "$repeat" | sed "s/^{/{\"round\":$round,\"far\":1,/" | tee -a "$log"
done
python3 - "$log" <<'EOF'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def med(what, n, t, r, far=False, f64=False, complex=False):
    return next(x["median_seconds"] for x in rows if x["what"] == what and x["n"] == n and x["threads"] == t
                and x["round"] == r and bool(x.get("far")) == far and bool(x.get("f64")) == f64
                and bool(x.get("complex")) == complex)
rounds = sorted({x["round"] for x in rows})
sizes = sorted({x["n"] for x in rows if x["what"] == "fftw"})
for n in sizes:
    for t in (1, 2):
        r = [med("psf", n, t, k) / med("fftw", n, t, k) for k in rounds]
        print(json.dumps({"ratio": "psf/fftw", "n": n, "threads": t, "median": statistics.median(r), "rounds": r}))
    r = [med("psf", n, 1, k, complex=True) / med("fftw", n, 1, k) for k in rounds]
    print(json.dumps({"ratio": "psf (complex mask)/fftw", "n": n, "threads": 1, "median": statistics.median(r), "rounds": r}))
    r = [med("psf", n, 1, k) / med("psf", n, 2, k) for k in rounds]
    print(json.dumps({"ratio": "psf 1 thread / 2 threads", "n": n, "median": statistics.median(r), "rounds": r}))
    # FFTW's own: what this machine gives a well-tuned transform for a second thread.
    r = [med("fftw", n, 1, k) / med("fftw", n, 2, k) for k in rounds]
    print(json.dumps({"ratio": "fftw 1 thread / 2 threads", "n": n, "median": statistics.median(r), "rounds": r}))
if 512 in sizes:
    r = [med("patch", 512, 1, k) / med("psf", 512, 1, k, complex=True) for k in rounds]
    print(json.dumps({"ratio": "patch/psf", "n": 512, "threads": 1, "median": statistics.median(r), "rounds": r}))
    r = [med("patch", 512, 1, k) / med("psf", 512, 1, k, far=True) for k in rounds]
    print(json.dumps({"ratio": "patch/far-field psf", "n": 512, "threads": 1, "median": statistics.median(r), "rounds": r}))
    r = [med("patch", 512, 1, k, f64=True) / med("psf", 512, 1, k, far=True) for k in rounds]
    print(json.dumps({"ratio": "f64 patch/far-field psf", "n": 512, "threads": 1, "median": statistics.median(r), "rounds": r}))
EOF
rm -f "$log"
# The same ratios call by call in one process (docs/bench/interleaved): each
# round runs every contender once, so the machine's slow spells cancel out
# of each round's quotient.
cargo build --release -q --manifest-path docs/bench/interleaved/Cargo.toml
# Both orders of making the contenders (see the harness's docs).
"$CARGO_TARGET_DIR/release/interleaved" "${INTERLEAVED_ROUNDS:-200}"
"$CARGO_TARGET_DIR/release/interleaved" "${INTERLEAVED_ROUNDS:-200}" reversed
