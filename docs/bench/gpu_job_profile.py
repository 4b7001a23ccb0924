#!/usr/bin/env python3
"""Where the CPU time of the plugin's GPU PSF job goes, by layer.

Reads `perf script -F ip,sym,dso` output of the thread that runs the
batched GPU PSF job (Bevy's "Async Compute Task Pool" thread, recorded
with call graphs) and puts each sample in one layer, the first that
matches from the leaf's stack:

  driver   the Vulkan driver: any frame in the driver's library, or a frame
           of `ash` (the Vulkan bindings, whose callees are the driver);
           on lavapipe this includes the software GPU's command handling,
           which a hardware GPU does in its own front end
  clock    the thread CPU clock the plugin reads to count its own time
  wgpu     wgpu and wgpu-core above the driver, split into the encoder's
           finish (commands encoded for the driver), the submission
           (including the retirement of earlier submissions) and the rest
           (recording, buffer writes)
  plugin   the plugin and the optics crate (planning, parameters)
  other    everything else (the task pool, the allocator from elsewhere)

Usage: gpu_job_profile.py perf_script.txt  (see docs/bench/gpu_job_profile.sh)
"""
import collections
import re
import sys

DRIVERS = ("libvulkan_lvp.so", "libnvidia", "libvulkan_radeon.so", "libvulkan_intel.so")


def stacks(path):
    cur = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            line = line.rstrip()
            if not line.strip():
                if cur:
                    yield cur
                cur = []
                continue
            m = re.match(r"\s*[0-9a-f]+\s+(.*?)\s+\((.*)\)$", line)
            if m:
                cur.append((m.group(1), m.group(2).rsplit("/", 1)[-1]))
    if cur:
        yield cur


def layer(stack):
    names = [s for s, _ in stack]
    dsos = [d for _, d in stack]
    if any(n.startswith("ash::") for n in names) or any(d.startswith(DRIVERS) for d in dsos):
        return "driver"
    if any("thread_cpu_time_s" in n for n in names):
        return "clock"
    if any(n.startswith(("wgpu_core::", "wgpu::", "wgpu_hal")) for n in names):
        if any("queue_submit" in n for n in names):
            return "wgpu: submit"
        if any("command_encoder_finish" in n for n in names):
            return "wgpu: finish"
        return "wgpu: record, writes"
    if any("bevy_windshield" in n or "windshield_optics" in n for n in names):
        return "plugin"
    return "other"


def main():
    counts = collections.Counter(layer(s) for s in stacks(sys.argv[1]))
    total = sum(counts.values())
    if total == 0:
        sys.exit("no samples")
    print(f"{total} samples")
    print("| layer | samples | share |")
    print("|---|---|---|")
    for name, n in counts.most_common():
        print(f"| {name} | {n} | {100 * n / total:.0f} % |")


if __name__ == "__main__":
    main()
