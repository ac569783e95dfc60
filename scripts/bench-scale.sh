#!/usr/bin/env bash
# What the swarm costs as it grows: launches it at each size, in lockstep and in real time
# (release build, no flight records), and prints one table row per size and clock, medians of
# the runs: real-time factor, the decision round's and sense to act's p50/p99, rounds not fully
# reported, ticks the world went on without every answer, CPU per tick (every process, as each
# says when it stops) and peak memory of the world and of the largest robot. Writes the table
# to runs/bench-scale/table.md and a log-log plot of CPU per tick against the number of robots
# to runs/bench-scale/cost-per-tick.svg, with the fitted exponent. The largest sizes are slow
# on two cores: 256 robots run at about 0.3 of real time in lockstep (some four minutes for
# the default 60 simulated s) and take some 25 s to come up.
#   scripts/bench-scale.sh [--sizes "3 16 64 128 256"] [--runs N] [--duration SIM_S]
#                          [--realtime-duration SIM_S] [--clock lockstep|realtime|both]
#                          [any launch option, e.g. --config FILE]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
sizes="3 16 64 128 256"
runs=3
duration=60
realtime_duration=10
clocks="lockstep realtime"
args=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --sizes) sizes="$2"; shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --realtime-duration) realtime_duration="$2"; shift 2 ;;
    --clock)
      case "$2" in
        both) clocks="lockstep realtime" ;;
        lockstep|realtime) clocks="$2" ;;
        *) echo "bench-scale: --clock is lockstep, realtime or both, not '$2'" >&2; exit 1 ;;
      esac
      shift 2 ;;
    -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) args+=("$1"); shift ;;
  esac
done
for n in $sizes; do
  if ! [[ "$n" =~ ^[0-9]+$ ]] || (( n < 1 )); then
    echo "bench-scale: --sizes takes robot counts (1 and up), not '$n'" >&2
    exit 1
  fi
done
cargo build --release --quiet --manifest-path "$root/Cargo.toml" \
  -p world-proc -p robot-proc -p swarm-tools --bins
out="$root/runs/bench-scale"
rm -rf "$out" && mkdir -p "$out"
total=$(( $(wc -w <<<"$sizes") * $(wc -w <<<"$clocks") * runs ))
done_runs=0
for i in $(seq 1 "$runs"); do
  for clock in $clocks; do
    for n in $sizes; do
      done_runs=$((done_runs + 1))
      printf '[%d/%d] %s, %d robots, run %d\n' "$done_runs" "$total" "$clock" "$n" "$i" >&2
      dir="$out/$clock-$n-$i"
      flags=(--quiet --robots "$n" --no-flight-record --out "$dir")
      if [[ "$clock" == realtime ]]; then
        flags+=(--realtime --duration "$realtime_duration")
      else
        flags+=(--duration "$duration")
      fi
      if ! "$target/release/swarm" launch "${flags[@]}" "${args[@]}" >"$out/$clock-$n-$i.txt" 2>&1; then
        echo "  the launch failed: $(grep -m1 -i 'error\|refused\|must' "$out/$clock-$n-$i.txt" || tail -1 "$out/$clock-$n-$i.txt")" >&2
      fi
    done
  done
done
exec python3 "$root/scripts/bench_scale_report.py" "$out" "$runs" "$sizes" "$clocks"
