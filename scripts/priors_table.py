#!/usr/bin/env python3
"""Assemble scripts/priors-table.sh's comparisons into one Markdown table (stdout) and
OUT/priors.json: per condition, particle count and symbol extraction, each prior's
exact-program rate, boundary F1 and N_eff mean / min / IQR, and the sign test over
seed-paired runs (attribution against baseline)."""
import json
import sys
from pathlib import Path

out = Path(sys.argv[1])
conditions = sys.argv[2:]
rows = []
for cond in conditions:
    for n in (20, 50, 200):
        for method in ("segments", "paper"):
            path = out / f"compare-{cond}-{n}-{method}.json"
            if not path.exists():
                continue
            c = json.loads(path.read_text())
            groups = {g["group"]: g["metrics"] for g in c["groups"]}
            if set(groups) != {"attribution", "baseline"}:
                continue
            diff = c["difference"]
            sign = c["a"] == "attribution"

            def m(prior, key):
                v = groups[prior].get(key)
                return None if v is None else v["mean"]

            def test(key):
                d = diff.get(key)
                if d is None or d["sign_test_p"] is None:
                    return "-"
                hi_a, hi_b = (d["a_higher"], d["b_higher"]) if sign else (d["b_higher"], d["a_higher"])
                return f"{hi_a}/{hi_b} p={d['sign_test_p']:.3g}"

            rows.append(
                {
                    "condition": cond,
                    "particles": n,
                    "extraction": method,
                    "runs": c["runs"],
                    **{
                        f"{p}_{k}": m(p, k)
                        for p in ("attribution", "baseline")
                        for k in ("exact", "f1", "n_eff_mean", "n_eff_min", "n_eff_iqr")
                    },
                    "exact_sign": test("exact"),
                    "f1_sign": test("f1"),
                    "n_eff_mean_sign": test("n_eff_mean"),
                    "n_eff_iqr_sign": test("n_eff_iqr"),
                }
            )
(out / "priors.json").write_text(json.dumps(rows, indent=1))


def f(v, digits=2):
    return "-" if v is None else f"{v:.{digits}f}"


print(
    "| condition | N | extraction | runs | exact A / B | F1 A / B | N_eff mean A / B | N_eff min A / B | N_eff IQR A / B | sign test exact (A>B / B>A) | F1 | N_eff mean | N_eff IQR |"
)
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    pair = lambda k, d=2: f"{f(r['attribution_' + k], d)} / {f(r['baseline_' + k], d)}"
    print(
        f"| {r['condition']} | {r['particles']} | {r['extraction']} | {r['runs']} | {pair('exact')} | {pair('f1', 3)} | "
        f"{pair('n_eff_mean')} | {pair('n_eff_min')} | {pair('n_eff_iqr')} | {r['exact_sign']} | {r['f1_sign']} | "
        f"{r['n_eff_mean_sign']} | {r['n_eff_iqr_sign']} |"
    )
print()
print("A = attribution prior, B = baseline prior; means over seeds (and over logs for the held-out demos);")
print("sign test over runs paired by log and seed, two-sided, as `funnel compare` gives it.")
