#!/usr/bin/env bash
# A PSF library baked by a Slurm job array: task k runs shard k of 4 (its
# index in SLURM_ARRAY_TASK_ID; an array starting at 1 works too, the
# programs subtract SLURM_ARRAY_TASK_MIN). Submit from the repository
# root after `bash deploy/build.sh "$HOME/windshield-bin"`:
#   sbatch --export=ALL,WINDSHIELD_BIN_DIR=$HOME/windshield-bin deploy/slurm/bake.sbatch
# then, when every task has ended: windshield-optics bake --verify library
# A failed task is re-run with `sbatch --array=K ...`; it skips finished items.
#SBATCH --job-name=windshield-bake
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --mem=1G
#SBATCH --time=00:30:00
#SBATCH --output=windshield-bake-%A_%a.log
set -euo pipefail
# The array's size: keep it equal to --array above.
SHARDS=4
root="${SLURM_SUBMIT_DIR:-$PWD}"
exec "$root/deploy/run-shard.sh" bake "${SPEC:-$root/deploy/slurm/spec.json}" "${OUT:-$root/library}" "$SHARDS"
