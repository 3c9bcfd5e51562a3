#!/usr/bin/env python3
"""Cost per sample of whole runs against the length of the recording: 6-D mouse
teleoperations of a Panda (random shape, 6 goals) of about 10 s, 60 s and 10 minutes,
several seeds each, since one log's content (its gains, hence its thinning, and how far
the proportional model over-splits it) moves a single figure by 2x or more. Each log is
run twice and the faster run kept; the stage times are the run record's own.

usage: scripts/cost-per-sample.py FUNNEL_BINARY [RATE_HZ] [SEEDS]
       (defaults: 100 Hz, seeds 1,2,3)
"""
import json, subprocess, sys, tempfile, os

# About 3.2 s a visit: 3 visits ~ 10 s, 19 ~ 60 s, 190 ~ 10 minutes.
LENGTHS = [(3, "10 s"), (19, "60 s"), (190, "10 min")]


def run(binary, log):
    out = subprocess.run([binary, "run", log, "--json", "--no-save"],
                         capture_output=True, text=True, check=True).stdout
    rec = json.loads(out)
    t = rec["timings"]
    return rec["summary"]["samples"], t["filter_s"], t["symbols_s"], sum(t.values())


def main():
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help"):
        print(__doc__.strip())
        sys.exit(0 if len(sys.argv) > 1 else 2)
    binary = sys.argv[1]
    rate = sys.argv[2] if len(sys.argv) > 2 else "100"
    seeds = (sys.argv[3] if len(sys.argv) > 3 else "1,2,3").split(",")
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for moves, label in LENGTHS:
            n = f = s = tot = 0.0
            for seed in seeds:
                log = os.path.join(tmp, f"mouse_{moves}_{seed}.mcap")
                subprocess.run([binary, "simulate", "arm", "--robot", "panda", "--profile",
                                "mouse", "--shape", "random", "--goals", "6", "--moves",
                                str(moves), "--rate", rate, "--seed", seed, "--out", log],
                               capture_output=True, check=True)
                best = min((run(binary, log) for _ in range(2)), key=lambda r: r[3])
                n += best[0]; f += best[1]; s += best[2]; tot += best[3]
            rows.append((label, n, f, s, tot))
            print(f"{label:>6}: {int(n):7d} samples over {len(seeds)} logs; per sample: "
                  f"filter {1e6 * f / n:5.1f} us, symbols {1e6 * s / n:5.1f} us, "
                  f"whole run {1e6 * tot / n:5.1f} us ({n / tot:,.0f} samples/s)", flush=True)
        base = rows[0][4] / rows[0][1]
        for label, n, _, _, tot in rows[1:]:
            print(f"whole-run cost per sample, {label} against {rows[0][0]}: "
                  f"{(tot / n) / base:.2f}x")


if __name__ == "__main__":
    main()
