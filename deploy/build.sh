#!/usr/bin/env bash
# Builds the batch programs (release) and puts them with run-shard.sh in
# DEST (default /out): the container's build step, and how a cluster
# without containers installs them (then WINDSHIELD_BIN_DIR=DEST).
set -euo pipefail
cd "$(dirname "$0")/.."
dest="${1:-/out}"
target="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked -p windshield_optics --bin windshield-optics
cargo build --release --locked --example night_drive
mkdir -p "$dest"
cp "$target/release/windshield-optics" "$target/release/examples/night_drive" deploy/run-shard.sh "$dest/"
