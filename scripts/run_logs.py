"""What a launch's processes said in their logs, for the benchmark scripts."""

import glob
import os
import re


def logged_cpu(run_dir, prefix):
    """CPU seconds each process whose log starts with `prefix` said it used when it stopped
    (`cpu_s=` on its last line; a restarted robot's log holds one per incarnation, summed)."""
    out = []
    for log in sorted(glob.glob(os.path.join(run_dir, "logs", prefix + "*.log"))):
        with open(log, errors="replace") as f:
            out.append(sum(float(x) for x in re.findall(r"cpu_s=([0-9.]+)", f.read())))
    return out
