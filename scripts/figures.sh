#!/usr/bin/env bash
# Draws the paper's Figures 2, 3 and 4 from the model (PNG, SVG and CSV of each).
#   scripts/figures.sh [--seed S] [--out DIR] [--config FILE]
# Defaults: the seed of config/swarm.toml, DIR = ./figures. `--help` lists every option.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release --quiet --manifest-path "$root/Cargo.toml" -p swarm-tools --bin swarm
exec "$target/release/swarm" figures "$@"
