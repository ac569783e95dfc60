"""The table and the plot of scripts/bench-scale.sh, from the run directories it made.

    python3 scripts/bench_scale_report.py OUT RUNS "SIZES" "CLOCKS"
"""

import json
import math
import os
import statistics
import sys

from run_logs import logged_cpu


def one_run(run_dir):
    """The figures of one launch, or None if it left no summary."""
    path = os.path.join(run_dir, "summary.json")
    if not os.path.isfile(path):
        return None
    with open(path) as f:
        s = json.load(f)
    rounds = s.get("rounds") or {}
    e2e = rounds.get("end_to_end_us") or {}
    sense = s.get("sense_to_act") or {}
    procs = s.get("processes") or []
    world_rss = [p["peak_rss_kib"] for p in procs if p["process"] == "world" and p["peak_rss_kib"]]
    robot_rss = [p["peak_rss_kib"] for p in procs if p["process"] != "world" and p["peak_rss_kib"]]
    robots = logged_cpu(run_dir, "robot-")
    world = sum(logged_cpu(run_dir, "world"))
    ticks = max(s.get("ticks", 0), 1)
    complete, incomplete = rounds.get("complete", 0), rounds.get("incomplete", 0)
    answered = sense.get("answered_ticks", 0)
    unanswered = sense.get("unanswered_ticks", 0)
    return {
        "rtf": s.get("real_time_factor", 0.0),
        "round_p50": e2e.get("p50", math.nan),
        "round_p99": e2e.get("p99", math.nan),
        "not_reported_pct": 100.0 * incomplete / max(complete + incomplete, 1),
        "sense_p50": sense.get("p50_us", math.nan),
        "sense_p99": sense.get("p99_us", math.nan),
        "unanswered_pct": 100.0 * unanswered / max(answered + unanswered, 1),
        "cpu_per_tick_us": 1e6 * (world + sum(robots)) / ticks,
        "world_cpu_s": world,
        "robot_cpu_s": max(robots) if robots else math.nan,
        "world_mib": max(world_rss) / 1024 if world_rss else math.nan,
        "robot_mib": max(robot_rss) / 1024 if robot_rss else math.nan,
        "end": s.get("end", "?"),
    }


def median(rows, key):
    values = [r[key] for r in rows if not math.isnan(r[key])]
    return statistics.median(values) if values else math.nan


COLUMNS = [
    ("real-time factor", "rtf", "{:.1f}"),
    ("round p50 µs", "round_p50", "{:.0f}"),
    ("round p99 µs", "round_p99", "{:.0f}"),
    ("rounds not fully reported", "not_reported_pct", "{:.2f}%"),
    ("sense to act p50 µs", "sense_p50", "{:.0f}"),
    ("sense to act p99 µs", "sense_p99", "{:.0f}"),
    ("ticks without every answer", "unanswered_pct", "{:.2f}%"),
    ("CPU per tick µs", "cpu_per_tick_us", "{:.0f}"),
    ("world CPU s", "world_cpu_s", "{:.2f}"),
    ("busiest robot CPU s", "robot_cpu_s", "{:.2f}"),
    ("world peak MiB", "world_mib", "{:.1f}"),
    ("largest robot peak MiB", "robot_mib", "{:.1f}"),
]


def fmt(spec, v):
    return "–" if isinstance(v, float) and math.isnan(v) else spec.format(v)


def exponent(points):
    """The least-squares slope of log(cost) against log(N), over N of 16 and more (or all)."""
    big = [(n, c) for n, c in points if n >= 16 and c > 0] or [(n, c) for n, c in points if c > 0]
    if len(big) < 2:
        return None
    xs = [math.log(n) for n, _ in big]
    ys = [math.log(c) for _, c in big]
    mx, my = statistics.mean(xs), statistics.mean(ys)
    den = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / den if den else None


def svg_plot(series, path):
    """A log-log plot of CPU per tick against robots, one line per clock, by hand (no library)."""
    w, h, pad = 640, 420, 60
    pts = [(n, c) for s in series.values() for n, c in s if c > 0]
    if not pts:
        return
    lx = [math.log10(n) for n, _ in pts]
    ly = [math.log10(c) for _, c in pts]
    x0, x1 = min(lx) - 0.1, max(lx) + 0.1
    y0, y1 = min(ly) - 0.2, max(ly) + 0.2
    sx = lambda v: pad + (math.log10(v) - x0) / (x1 - x0) * (w - 2 * pad)
    sy = lambda v: h - pad - (math.log10(v) - y0) / (y1 - y0) * (h - 2 * pad)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
           f'<rect width="{w}" height="{h}" fill="white"/>',
           f'<line x1="{pad}" y1="{h - pad}" x2="{w - pad}" y2="{h - pad}" stroke="black"/>',
           f'<line x1="{pad}" y1="{pad}" x2="{pad}" y2="{h - pad}" stroke="black"/>',
           f'<text x="{w / 2}" y="{h - 15}" text-anchor="middle">robots (log)</text>',
           f'<text x="15" y="{h / 2}" transform="rotate(-90 15 {h / 2})" text-anchor="middle">CPU per tick, µs (log)</text>']
    for n in sorted({n for n, _ in pts}):
        out.append(f'<text x="{sx(n):.1f}" y="{h - pad + 16}" text-anchor="middle">{n}</text>')
    for e in range(math.floor(y0), math.ceil(y1) + 1):
        if y0 <= e <= y1:
            out.append(f'<text x="{pad - 6}" y="{sy(10 ** e) + 4:.1f}" text-anchor="end">{10 ** e:g}</text>')
    colours = {"lockstep": "#1f77b4", "realtime": "#d62728"}
    for k, (clock, s) in enumerate(sorted(series.items())):
        s = [(n, c) for n, c in s if c > 0]
        c = colours.get(clock, "black")
        line = " ".join(f"{sx(n):.1f},{sy(v):.1f}" for n, v in s)
        out.append(f'<polyline points="{line}" fill="none" stroke="{c}" stroke-width="2"/>')
        out += [f'<circle cx="{sx(n):.1f}" cy="{sy(v):.1f}" r="3" fill="{c}"/>' for n, v in s]
        slope = exponent(s)
        label = clock + (f" (N^{slope:.2f})" if slope is not None else "")
        out.append(f'<text x="{pad + 10}" y="{pad + 16 * (k + 1)}" fill="{c}">{label}</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    out, runs = sys.argv[1], int(sys.argv[2])
    sizes = [int(n) for n in sys.argv[3].split()]
    clocks = sys.argv[4].split()
    head = "| clock | robots | runs | " + " | ".join(c[0] for c in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (3 + len(COLUMNS))]
    series = {}
    for clock in clocks:
        for n in sizes:
            rows = [r for r in (one_run(f"{out}/{clock}-{n}-{i}") for i in range(1, runs + 1)) if r]
            if not rows:
                lines.append(f"| {clock} | {n} | 0 | the launch failed: see {out}/{clock}-{n}-1.txt |")
                continue
            cells = [fmt(spec, median(rows, key)) for _, key, spec in COLUMNS]
            lines.append(f"| {clock} | {n} | {len(rows)} | " + " | ".join(cells) + " |")
            series.setdefault(clock, []).append((n, median(rows, "cpu_per_tick_us")))
    notes = []
    for clock, s in sorted(series.items()):
        slope = exponent(s)
        if slope is not None:
            notes.append(f"{clock}: CPU per tick grows as N^{slope:.2f} (least squares over N ≥ 16)")
    table = "\n".join(lines + [""] + notes)
    print(table)
    with open(os.path.join(out, "table.md"), "w") as f:
        f.write(table + "\n")
    svg_plot(series, os.path.join(out, "cost-per-tick.svg"))
    print(f"\nwritten: {out}/table.md, {out}/cost-per-tick.svg")


if __name__ == "__main__":
    main()
