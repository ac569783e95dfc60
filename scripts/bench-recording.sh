#!/usr/bin/env bash
# What recording a run costs: launches the same swarm in pairs, side by side, with its flight
# records and run.mcap and without (--no-flight-record), and prints the median real-time factor
# of each, the time writing run.mcap took after the run, and the sizes of flight/ and run.mcap
# per simulated minute. Release build.
#   scripts/bench-recording.sh [--pairs N] [--realtime] [any launch option, e.g. --robots 8]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
pairs=5
args=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --pairs) pairs="$2"; shift 2 ;;
    *) args+=("$1"); shift ;;
  esac
done
cargo build --release --quiet --manifest-path "$root/Cargo.toml" \
  -p world-proc -p robot-proc -p swarm-tools --bins
out="$root/runs/bench-recording"
rm -rf "$out" && mkdir -p "$out"
for i in $(seq 1 "$pairs"); do
  printf 'pair %d of %d\n' "$i" "$pairs" >&2
  "$target/release/swarm" launch --quiet "${args[@]}" --out "$out/recorded-$i" >/dev/null
  "$target/release/swarm" launch --quiet "${args[@]}" --no-flight-record --out "$out/bare-$i" >/dev/null
done
python3 - "$out" "$pairs" "$root/scripts" <<'PY'
import json, os, statistics, sys
out, pairs = sys.argv[1], int(sys.argv[2])
def summary(kind, i):
    return json.load(open(f"{out}/{kind}-{i}/summary.json"))
def size(path):
    if os.path.isfile(path):
        return os.path.getsize(path)
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(path) for f in fs)
rec = [summary("recorded", i) for i in range(1, pairs + 1)]
bare = [summary("bare", i) for i in range(1, pairs + 1)]
med = lambda xs: statistics.median(xs)
rtf_rec = med([s["real_time_factor"] for s in rec])
rtf_bare = med([s["real_time_factor"] for s in bare])
minutes = rec[0]["sim_time_s"] / 60
flight = med([size(f"{out}/recorded-{i}/flight") for i in range(1, pairs + 1)])
mcap = med([s["mcap"]["bytes"] for s in rec])
export = [s["mcap"]["export_s"] for s in rec]
mib = 1024 * 1024
print(f"{rec[0]['robots']} robots, {rec[0]['clock']}, {rec[0]['sim_time_s']:.0f} simulated s, {pairs} pairs side by side")
print(f"real-time factor, median: recorded {rtf_rec:.1f}, without flight records {rtf_bare:.1f} ({rtf_rec / rtf_bare:.2f}x)")
pairwise = sorted(r["real_time_factor"] / b["real_time_factor"] for r, b in zip(rec, bare))
print(f"  recorded / bare within each pair: median {med(pairwise):.2f}x, from {pairwise[0]:.2f}x to {pairwise[-1]:.2f}x")
sys.path.insert(0, sys.argv[3])
from run_logs import logged_cpu
cpu = lambda kind, i, who: sum(logged_cpu(f"{out}/{kind}-{i}", who))
for who, name in (("robot-", "the robots"), ("world", "the world")):
    c_rec = med([cpu("recorded", i, who) for i in range(1, pairs + 1)])
    c_bare = med([cpu("bare", i, who) for i in range(1, pairs + 1)])
    if c_bare > 0:
        print(f"CPU of {name}, median: recorded {c_rec:.2f} s, without {c_bare:.2f} s ({c_rec / c_bare:.2f}x)")
runs = lambda ss: ", ".join("%.1f" % s["real_time_factor"] for s in ss)
print(f"  recorded runs: {runs(rec)}")
print(f"  bare runs:     {runs(bare)}")
print(f"writing run.mcap after the run: median {med(export):.2f} s (min {min(export):.2f}, max {max(export):.2f})")
print(f"flight/: {flight / mib:.1f} MiB, {flight / mib / minutes:.2f} MiB per simulated minute")
print(f"run.mcap: {mcap / mib:.1f} MiB, {mcap / mib / minutes:.2f} MiB per simulated minute")
PY
