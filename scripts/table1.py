#!/usr/bin/env python3
"""The paper's Table I on one log: `funnel run` at N particles for SEEDS seeds with each
prior; N_eff statistics over every step of the demo (one value per joint sample, before
resampling), then mean and sd over seeds, with boundary F1, K and how often the program
equals the true one.

usage: scripts/table1.py FUNNEL LOG [--particles 50] [--seeds 20] [--saliency FILE]
"""
import argparse, json, statistics, subprocess

ap = argparse.ArgumentParser()
ap.add_argument("funnel"); ap.add_argument("log")
ap.add_argument("--particles", type=int, default=50)
ap.add_argument("--seeds", type=int, default=20)
ap.add_argument("--saliency")
ap.add_argument("--set", action="append", default=[], help="KEY=VALUE passed to funnel run")
a = ap.parse_args()
rows = {}
for prior in ["attribution", "baseline"]:
    runs = []
    for seed in range(a.seeds):
        cmd = [a.funnel, "run", a.log, "--json", "--prior", prior, "--particles", str(a.particles), "--seed", str(seed)]
        for kv in a.set:
            cmd += ["--set", kv]
        if prior == "attribution" and a.saliency:
            cmd += ["--saliency", a.saliency]
        r = json.loads(subprocess.run(cmd, capture_output=True, check=True).stdout)
        runs.append(r)
    rows[prior] = runs
def ms(v):
    return f"{statistics.mean(v):.2f} ± {statistics.stdev(v) if len(v) > 1 else 0:.2f}"
print(f"{a.log}, N = {a.particles}, {a.seeds} seeds per prior; N_eff over all {rows['baseline'][0]['samples']} steps")
print("| prior | N_eff mean | N_eff max | N_eff min | N_eff IQR | boundary F1 | K | program exact |")
print("|---|---|---|---|---|---|---|---|")
for prior, runs in rows.items():
    n = [r["n_eff"] for r in runs]
    sc = [r["score"] for r in runs]
    print(f"| {prior} | {ms([x['mean'] for x in n])} | {ms([x['max'] for x in n])} | {ms([x['min'] for x in n])} | "
          f"{ms([x['iqr'] for x in n])} | {ms([s['f1'] for s in sc])} | {ms([s['found_controllers'] for s in sc])} | "
          f"{sum(s['program_matches'] for s in sc)}/{len(sc)} |")
