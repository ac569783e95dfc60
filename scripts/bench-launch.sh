#!/usr/bin/env bash
# Measures the default swarm: launches it several times (release build) and prints each run's
# real-time factor and each process's peak resident memory, with medians.
#   scripts/bench-launch.sh [--runs N] [--robots N] [--duration SIM_SECONDS] [--config FILE] [--out DIR]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release --quiet --manifest-path "$root/Cargo.toml" \
  -p world-proc -p robot-proc -p swarm-tools --bins
exec "$target/release/swarm" bench-launch "$@"
