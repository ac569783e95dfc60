#!/usr/bin/env bash
# The fault bench across hosts: a real-time swarm over two network namespaces (as root),
# robot 3 alone on host b, struck again and again (robot 3 killed, host b's gateway killed,
# host b cut off for 1 s, and for 15 s); prints, per fault, how long the robots left took to
# decide again and how long after the heal the swarm was one again (p50/p99/max), and whether
# any epoch had two pivots or any learned record went back. Exits 1 if either happened.
#   scripts/fault-bench-hosts.sh [--cycles N] [--long-cuts N] [--out FILE.json]
# The namespaces, processes and files it makes are removed at the end, also on failure.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
if [[ " $* " == *" --help "* || " $* " == *" -h "* ]]; then sed -n '2,8p' "$0"; exit 0; fi
cargo build --release --quiet --manifest-path "$root/Cargo.toml" \
  -p world-proc -p robot-proc -p swarm-gateway -p swarm-tests --bins
exec "$target/release/fault-bench-hosts" "$@"
