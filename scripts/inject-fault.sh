#!/usr/bin/env bash
# Carries out a fault plan against a swarm already running (started by launch-swarm.sh with
# --swarm ID, or any launch whose id you know), and writes each fault into its recording.
#   scripts/inject-fault.sh --swarm ID [--robots N] --plan FILE [--fault-seed S]
#                           [--hosts FILE --host NAME [--netns NS]]
# A plan has one fault a line, e.g.
#   kill robot-2 at 12.5 s
#   stop pivot at 20 s for 3 s
#   kill random at 30 s
#   cut host-b at 40 s for 5 s     # across hosts: run it on host b, in its --netns
# `at` is the swarm's simulated time, `for` wall time. To fault a run you launch yourself,
# launch-swarm.sh --faults FILE does the same from inside the launcher.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release --quiet --manifest-path "$root/Cargo.toml" -p swarm-tools --bin swarm
exec "$target/release/swarm" inject "$@"
