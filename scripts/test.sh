#!/usr/bin/env bash
# Runs every test of the workspace: unit and property tests beside the code, and the
# end-to-end tests in tests/ that run the real programs. Extra arguments go to the test runner
# (cargo nextest when installed, cargo test otherwise), e.g. scripts/test.sh -E 'test(figures)'.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# the end-to-end tests run the programs themselves, so build them first
cargo build --workspace --bins
# run.mcap is checked with a reader nobody here wrote: PyPI's mcap package, in a virtual
# environment of the tests' own (made once, under target/)
py="$root/target/py"
if ! "$py/bin/python" -c "import mcap" 2>/dev/null; then
  python3 -m venv "$py"
  "$py/bin/pip" install --quiet --disable-pip-version-check "mcap==1.6.0"
fi
export MCAP_PYTHON="$py/bin/python"
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --no-fail-fast "$@"
  cargo test --workspace --doc --quiet
else
  cargo test --workspace --no-fail-fast "$@"
fi
