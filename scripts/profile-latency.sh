#!/usr/bin/env bash
# Profiles the latency of group decisions in one run: the real swarm's rounds (real time, a
# round per control tick at the rate), a bare iceoryx2 relay of the same topology and message
# sizes (the transport floor), the same relay with iceoryx2's semaphore (futex) event, and
# the same relay over Unix domain sockets. Prints one table
# (hop 1, hop 2, broadcast, end to end: p50 p90 p99 p99.9 max, µs) and the ratios; writes
# latency.csv, latency.json and latency.png into DIR.
#   scripts/profile-latency.sh [--robots N (3)] [--rounds R (5000)] [--rate HZ (1000)]
#                              [--mode event|spin] [--pin CPUS] [--scheduling batch|normal]
#                              [--out DIR (runs/profile)]
#                              [--budget p99=DURATION] [--kill-at ROUND] [--sweep]
# --budget exits non-zero when the swarm's end-to-end p99 exceeds it (for CI).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release --quiet --manifest-path "$root/Cargo.toml" --workspace --bins
exec "$target/release/swarm" profile-latency "$@"
