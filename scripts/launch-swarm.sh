#!/usr/bin/env bash
# Launches a swarm: the world and N robots as separate processes over iceoryx2, in a fresh
# namespace; shows progress, stops everything on Ctrl-C or at the end, removes the
# shared-memory files, and prints what the robots did.
#   scripts/launch-swarm.sh [--robots N] [--seed S] [--duration SIM_SECONDS] [--config FILE]
#                           [--realtime] [--out DIR] [--respawn] [--faults PLAN]
#                           [--hosts FILE --host NAME --swarm ID [--netns NS]]
# Writes summary.json, recording.bin, trajectory.png, config.toml, config/iceoryx2.toml and logs/ into DIR
# (default runs/<unix time>-<swarm id>). `--help` lists every option.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
packages=(-p world-proc -p robot-proc -p swarm-tools)
# one host of a swarm that spans hosts needs its gateway (Zenoh: a longer first build)
for arg in "$@"; do
  if [[ "$arg" == "--hosts" || "$arg" == --hosts=* ]]; then
    packages+=(-p swarm-gateway)
  fi
done
cargo build --release --quiet --manifest-path "$root/Cargo.toml" "${packages[@]}" --bins
exec "$target/release/swarm" launch "$@"
