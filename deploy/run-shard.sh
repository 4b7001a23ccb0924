#!/usr/bin/env bash
# The one command each shard of a batch run executes: in the container
# (its entry point), in a Kubernetes Indexed Job's pod, in a Slurm array
# task, and in the project's own test of these recipes.
#
#   run-shard.sh bake  SPEC.json    OUT_DIR SHARDS   # a PSF library
#   run-shard.sh drive RUNLIST.json OUT_DIR SHARDS   # headless night drives
#
# The shard's index comes from the engine: JOB_COMPLETION_INDEX
# (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm, less SLURM_ARRAY_TASK_MIN).
# The programs live in WINDSHIELD_BIN_DIR (the image's /usr/local/bin).
# Headless rendering uses whatever Vulkan driver the node has: Mesa's
# lavapipe (in the image) on a CPU node, the vendor's driver that a GPU
# node's container runtime mounts.
set -euo pipefail
if [[ $# -ne 4 ]]; then
  echo "usage: run-shard.sh bake|drive SPEC OUT_DIR SHARDS" >&2
  exit 2
fi
kind=$1 spec=$2 out=$3 shards=$4
bin="${WINDSHIELD_BIN_DIR:-/usr/local/bin}"
case "$kind" in
  bake) exec "$bin/windshield-optics" bake --spec "$spec" --out "$out" --shard-count "$shards" ;;
  drive) exec "$bin/night_drive" --run-list "$spec" --out "$out" --shard-count "$shards" ;;
  *) echo "run-shard.sh: kind = $kind is invalid: must be bake or drive" >&2; exit 2 ;;
esac
