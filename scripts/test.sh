#!/usr/bin/env bash
# Runs every test of the workspace: unit and property tests beside the code, and the
# end-to-end tests in tests/ that run the real programs. Extra arguments go to the test runner
# (cargo nextest when installed, cargo test otherwise), e.g. scripts/test.sh -E 'test(figures)'.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# the end-to-end tests run the programs themselves, so build them first
cargo build --workspace --bins
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --no-fail-fast "$@"
  cargo test --workspace --doc --quiet
else
  cargo test --workspace --no-fail-fast "$@"
fi
