#!/usr/bin/env bash
# A swarm on one host against the same swarm over two hosts (network namespaces joined by a
# veth pair, as root), run after run, side by side: the launch's real-time factor and the
# round's end to end and relay p50/p99, from each run's summary.json. Over two hosts twice:
# the gateways on QUIC with the swarm's credentials (the default), and on plain TCP; for each,
# every leg of the relay marked local or remote, beside Zenoh's own ping-pong between the same
# two namespaces over the same link (one way, a relay frame's size), and (QUIC) a bare relay of
# the same topology through the same gateways (bare-relay-hosts), measured in the same run.
#   scripts/bench-hosts.sh [--runs N] [--duration SIM_SECONDS] [--realtime]
# The namespaces are made here and removed at the end, also on failure or Ctrl-C.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
runs=3 duration=20 clock=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --runs) runs="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --realtime) clock=(--realtime); shift ;;
    -h|--help) sed -n '2,6p' "$0"; exit 0 ;;
    *) echo "unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
cargo build --release --quiet --manifest-path "$root/Cargo.toml" \
  -p world-proc -p robot-proc -p swarm-tools -p swarm-gateway -p swarm-tests --bins
swarm="$target/release/swarm"
id=$$ out="$(mktemp -d)"
a="bh$id-a" b="bh$id-b"
pong=""
cleanup() {
  [[ -n "$pong" ]] && kill "$pong" 2>/dev/null || true
  ip netns del "$a" 2>/dev/null || true; ip netns del "$b" 2>/dev/null || true; rm -rf "$out"
}
trap cleanup EXIT
ip netns add "$a"; ip netns add "$b"
ip link add "bva$id" type veth peer name "bvb$id"
ip link set "bva$id" netns "$a"; ip link set "bvb$id" netns "$b"
ip -n "$a" addr add 10.250.0.1/24 dev "bva$id"; ip -n "$b" addr add 10.250.0.2/24 dev "bvb$id"
for ns in "$a" "$b"; do ip -n "$ns" link set lo up; done
ip -n "$a" link set "bva$id" up; ip -n "$b" link set "bvb$id" up
cat > "$out/hosts.toml" <<EOF
[[host]]
name = "a"
address = "10.250.0.1"
robots = [1, 2]
world = true

[[host]]
name = "b"
address = "10.250.0.2"
robots = [3]
EOF
"$swarm" credentials --hosts "$out/hosts.toml" >/dev/null
row() { # where, summary.json
  python3 - "$1" "$2" <<'PY'
import json, sys
s = json.load(open(sys.argv[2]))
r = s["rounds"]; e = r.get("end_to_end_us") or {}; l = r.get("relay_us") or {}
print(f"{sys.argv[1]:<10} {s['real_time_factor']:>7.1f} {r['complete']:>7} {e.get('p50', 0):>9.0f} {e.get('p99', 0):>9.0f} {l.get('p50', 0):>9.0f} {l.get('p99', 0):>9.0f}")
PY
}
legs() { # summary.json, floor.json [bare.json]: each leg local or remote (1, 2 on a; 3 on b)
  python3 - "$@" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); floor = json.load(open(sys.argv[2]))["one_way_us"]
bare = {m["robot"]: m for m in json.load(open(sys.argv[3]))} if len(sys.argv) > 3 else None
host = {1: "a", 2: "a", 3: "b"}
out = []
for leg in s["rounds"]["legs"]:
    f, t, us = leg["from"], leg["to"], leg["us"] or {}
    if t is None:
        name, remote = f"broadcast {f}", any(h != host[f] for h in host.values())
    else:
        name, remote = f"{f}->{t}", host[f] != host[t]
    if leg["rounds"] >= 10:
        out.append(f"{name} {'remote' if remote else 'local'} {us.get('p50', 0):.0f}/{us.get('p99', 0):.0f}")
print(f"             legs p50/p99 us: {', '.join(out)}; zenoh one way {floor['p50']:.0f}/{floor['p99']:.0f}")
if bare:
    leg = lambda m, k: bare[m][k] or {"p50": 0, "p99": 0}
    cast = max((leg(m, "broadcast_in_us") for m in (1, 2)), key=lambda x: x["p50"])
    hops = [("1->2", leg(2, "relay_in_us")), ("2->3", leg(3, "relay_in_us")), ("broadcast 3", cast)]
    print("             bare relay through the gateways: " + ", ".join(f"{n} {v['p50']:.0f}/{v['p99']:.0f}" for n, v in hops))
PY
}
floor() { # links, credentials of a, of b -> one-way JSON from a ping in b to a pong in a
  local links="$1" port=7450 creds_a=() creds_b=()
  if [[ "$links" == quic ]]; then
    local c="$out/hosts.credentials"
    creds_a=(--ca "$c/ca.pem" --cert "$c/a.pem" --key "$c/a.key")
    creds_b=(--ca "$c/ca.pem" --cert "$c/b.pem" --key "$c/b.key")
  fi
  ip netns exec "$a" "$target/release/zenoh-pingpong" pong --listen "$links/10.250.0.1:$port" "${creds_a[@]}" >/dev/null 2>&1 &
  pong=$!
  ip netns exec "$b" "$target/release/zenoh-pingpong" ping --connect "$links/10.250.0.1:$port" \
    "${creds_b[@]}" --count 2000 --rate 1000
  kill "$pong" 2>/dev/null || true; wait "$pong" 2>/dev/null || true; pong=""
}
echo "where          RTF  rounds  e2e p50us e2e p99us relay p50 relay p99"
for i in $(seq 1 "$runs"); do
  "$swarm" launch --quiet --duration "$duration" "${clock[@]}" --out "$out/one-$i" >/dev/null
  row "one host" "$out/one-$i/summary.json"
  for links in quic tcp; do
    sw="bh$id$i$links" insecure=()
    [[ "$links" == tcp ]] && insecure=(--insecure)
    "$swarm" launch --quiet --duration "$duration" "${clock[@]}" --swarm "$sw" --hosts "$out/hosts.toml" \
      "${insecure[@]}" --host b --netns "$b" --out "$out/b-$i-$links" >/dev/null &
    "$swarm" launch --quiet --duration "$duration" "${clock[@]}" --swarm "$sw" --hosts "$out/hosts.toml" \
      "${insecure[@]}" --host a --netns "$a" --out "$out/a-$i-$links" >/dev/null
    wait
    floor "$links" > "$out/floor-$i-$links.json"
    bare=()
    if [[ "$links" == quic ]]; then
      "$target/release/bare-relay-hosts" --rounds 2000 --rate 500 > "$out/bare-$i.json"
      bare=("$out/bare-$i.json")
    fi
    row "two, $links" "$out/a-$i-$links/summary.json"
    legs "$out/a-$i-$links/summary.json" "$out/floor-$i-$links.json" "${bare[@]}"
  done
done
