#!/usr/bin/env bash
# Kills random robots of a respawning real-time swarm N times (the pivot included), stops some
# past the liveness deadline, and prints how fast the swarm found them, elected a new pivot and
# took them back, as percentiles, with the rounds lost, learned records lost, stale files and
# errors left. Writes fault-bench.json and fault-bench.csv into the run directory.
#   scripts/fault-bench.sh [--kills N (200)] [--stops M (20)] [--robots R (3)] [--seed S]
#                          [--out DIR (runs/fault-bench)] [--strict]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release --quiet --manifest-path "$root/Cargo.toml" --workspace --bins
exec "$target/release/swarm" fault-bench "$@"
