#!/usr/bin/env bash
# Where the CPU time of the batched GPU PSF job goes, by layer (driver,
# wgpu, the plugin): benches/moving_sources.rs's balanced GPU row runs, and
# once it is warm, perf records the thread that runs the job (Bevy's async
# compute pool) with call graphs for RECORD_S seconds; gpu_job_profile.py
# then sorts the samples. Only that thread is recorded, so the file stays
# small even where a software GPU keeps every core busy.
# Needs: perf (kernel.perf_event_paranoid <= 2). Output: the frames recorded
# and a Markdown table.
set -euo pipefail
cd "$(dirname "$0")/../.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/bevy_windshield_diffraction-target}"
# BENCH=path profiles a moving_sources binary built elsewhere (an A/B pair).
bench=${BENCH:-}
[[ -n "$bench" ]] || bench=$(cargo bench --features test-utils --bench moving_sources --no-run 2>&1 |
  sed -n 's/.*Executable .*(\(.*moving_sources-[0-9a-f]*\))/\1/p' | tail -1)
# KEEP=dir keeps the recording and its stacks there.
data="${KEEP:-$(mktemp -d)}"
mkdir -p "$data"
trap '[[ -n "${KEEP:-}" ]] || rm -rf "$data"; kill "$pid" 2>/dev/null || true' EXIT
ONLY="${ONLY:-balanced/Gpu/parked}" FRAMES="${FRAMES:-60}" "$bench" --bench >"$data/bench.txt" 2>&1 &
pid=$!
sleep "${WARM_S:-45}"
tid=$(grep -l '^Async Compute' /proc/"$pid"/task/*/comm 2>/dev/null | head -1 | cut -d/ -f5 || true)
[[ -n "$tid" ]] || { echo "no async compute thread in $pid" >&2; exit 1; }
timeout "${RECORD_S:-60}" perf record -q -t "$tid" -F "${FREQ:-20000}" --call-graph dwarf,16384 \
  -o "$data/perf.data" >/dev/null 2>&1 || true
perf script -i "$data/perf.data" -F ip,sym,dso 2>/dev/null >"$data/stacks.txt"
echo "# $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); ${ONLY:-balanced/Gpu/parked}"
python3 docs/bench/gpu_job_profile.py "$data/stacks.txt"
