#!/usr/bin/env python3
"""The reproduction table from scripts/reproduce.sh's outputs: each claim of the paper,
the paper's figure, Funnel's figure from this run, and the command that gives it."""
import json
import sys
from pathlib import Path

out = Path(sys.argv[1])
wall = int(sys.argv[2]) if len(sys.argv) > 2 else None


def load(name):
    p = out / name
    return json.loads(p.read_text()) if p.exists() else None


rows = []
insp = load("inspection-run.json")
if insp:
    s, sc = insp["summary"], insp["score"]
    rows.append((
        "Inspection demo: program of a loop over a palindrome of visits (Listing 1)",
        "the program recovered exactly; 5 controllers",
        f"K = {s['k']}, {s['controllers']} controllers, boundary F1 {sc['f1']:.3f}, "
        f"program matches the demonstrator's: {'yes' if sc['program_matches'] else 'no'}",
        "funnel run fixtures/inspection.mcap",
    ))
priors = load("priors/priors.json")
if priors:
    t1 = [r for r in priors if r["condition"] == "paper-scene" and r["particles"] == 50
          and r["extraction"] == "segments"]
    cmp = load("priors/compare-paper-scene-50-segments.json")
    if t1 and cmp:
        g = {x["group"]: x["metrics"] for x in cmp["groups"]}
        fig = lambda p: " / ".join(f"{g[p][k]['mean']:.2f}" for k in ("n_eff_mean", "n_eff_max", "n_eff_min", "n_eff_iqr"))
        d = cmp["difference"]
        rows.append((
            "Table I: N_eff (mean / max / min / IQR), N = 50, attribution against baseline",
            "attribution 32.12 / 48.73 / 3.80 / 12.45; baseline 28.12 / 42.96 / 1.00 / 7.60",
            f"attribution {fig('attribution')}; baseline {fig('baseline')} "
            f"(mean over {g['attribution']['n_eff_mean']['count']} seeds; attribution higher mean N_eff in "
            f"{d['n_eff_mean']['a_higher'] if cmp['a'] == 'attribution' else d['n_eff_mean']['b_higher']} of "
            f"{d['n_eff_mean']['pairs']} seeds, sign test p = {d['n_eff_mean']['sign_test_p']:.3g})",
            "funnel sweep fixtures/inspection.mcap --priors baseline,attribution --seeds 1..20 --particles 50; funnel compare --by prior -N 50",
        ))
    changed = [r for r in priors if r["attribution_exact"] != r["baseline_exact"]]
    rows.append((
        "The attribution prior is needed: without it inference fails to find the controllers",
        "baseline prior fails (qualitative, Fig. 5)",
        f"exact-program rate differs between the priors in {len(changed)} of {len(priors)} "
        "settings (conditions x N x extraction, table in priors/priors.md): "
        + ("; ".join(f"{r['condition']} N={r['particles']} {r['extraction']}: "
                     f"{r['attribution_exact']:.2f} vs {r['baseline_exact']:.2f}" for r in changed[:6])
           if changed else "never"),
        "scripts/priors-table.sh OUT",
    ))
lgs = load("lgs-inspection.json")
if lgs and insp:
    f = lgs["fit"]
    rows.append((
        "Linear-Gaussian models (conditional GMM, BIC) against the task model's controllers",
        "15 models against 5",
        f"{f['k']} models (BIC by K = 1..{len(f['bic'])}) against {insp['summary']['k']}",
        "funnel baseline lgs fixtures/inspection.mcap",
    ))
suite = load("lgs-suite/lgs-suite.json")
if suite:
    rows.append((
        "Linear-Gaussian models against the task model's controllers, on the held-out suite",
        "(the paper has one demo)",
        f"{suite['demos']} demos: {suite['lgs_models_mean']:.1f} models on average against Funnel's "
        f"K {suite['funnel_k_mean']:.1f}; more models than K on {suite['lgs_more_models']}, as many on "
        f"{suite['lgs_same_models']}, fewer on {suite['lgs_fewer_models']}",
        "scripts/lgs-suite.sh OUT",
    ))
tower, lgs_t = load("tower-run.json"), load("lgs-tower.json")
if tower:
    st = tower.get("stages") or {}
    moves = st.get("moves", [])
    per = [len(m["controllers"]) for m in moves]
    pats = "; ".join(f"{n} x {p}" for p, n in st.get("patterns", []))
    rows.append((
        "Tower task: unique controllers, and controllers per block move",
        "15 unique controllers; 4 per block move (position gripper, close and raise, position block, open and raise)",
        f"{tower['summary']['k']} unique controllers over {tower['summary']['controllers']}; "
        f"{'/'.join(map(str, per))} per block move ({pats}); program matches: "
        f"{'yes' if tower['score']['program_matches'] else 'no'}"
        + (f"; linear-Gaussian models: {lgs_t['fit']['k']}" if lgs_t else ""),
        "funnel simulate tower --out tower.mcap; funnel run tower.mcap",
    ))
gr = load("grounding.json")
if gr:
    figs = "; ".join(
        f"{m['method']}: median {m['all']['median']:.1f} px (IQR {m['all']['q1']:.1f} to {m['all']['q3']:.1f}, "
        f"max {m['all']['max']:.1f}), {sum(m['not_found'])} objects not found"
        for m in gr["methods"]
    )
    rows.append((
        "Grounding: projection error of each symbol's predicted goal in rearranged scenes",
        f"box plots over 400 test images (Fig. 8; no figure in the text)",
        f"{gr['test_scenes']} scenes; {figs}",
        "funnel ground RUN --out G --method both",
    ))
ex = load("execute-scenes.json")
if ex:
    by = {m["method"]: m for m in ex["methods"]}
    fig = "; ".join(f"{k}: {m['scenes_ok']}/{m['scenes']} scenes, {m['moves_right']}/{m['moves']} moves right"
                    for k, m in by.items())
    rows.append((
        "Synthesis in new scenes: the grounded program runs where the objects were moved; the end-to-end network fails there",
        "the program executes in the original order (qualitative); the end-to-end model fails",
        fig,
        "funnel execute RUN --grounding G --scenes 20",
    ))

def cm(errors):
    v = sorted(e for e in errors if e == e)
    if not v:
        return "-"
    return f"{100 * v[len(v) // 2]:.2f} / {100 * v[-1]:.2f} cm"

conditions = []
for c in ["rearranged", "distractor", "brightness", "swapped"]:
    st = load(f"execute-{c}.json")
    if not st:
        continue
    for m in st["methods"]:
        if m["method"] != "keypoint":
            continue
        wrong = m["scenes"] - m["scenes_ok"] - m["scenes_unread"]
        conditions.append((c, st["first_seed"], m["scenes"], m["scenes_ok"], m["scenes_ambiguous"],
                           m["scenes_unread"] - m["scenes_ambiguous"], wrong, m["scenes_looked"],
                           cm(m["goal_errors_m"])))

print("| claim | paper | Funnel | command |")
print("|---|---|---|---|")
for r in rows:
    print("| " + " | ".join(x.replace("|", "\\|") for x in r) + " |")
if conditions:
    print("\nBeyond the paper, keypoint grounding (`funnel execute RUN --grounding G --scenes N --first-seed S --condition C --no-end-to-end`):\n")
    print("| condition | seeds | scenes right | refused: two objects alike | unread otherwise | wrong | read from the look pose | goal error median / worst |")
    print("|---|---|---|---|---|---|---|---|")
    for c, s0, n, ok, amb, unread, wrong, looked, err in conditions:
        print(f"| {c} | {s0}..{s0 + n - 1} | {ok}/{n} | {amb} | {unread} | {wrong} | {looked} | {err} |")
if wall is not None:
    print(f"\n`scripts/reproduce.sh` wall time on this machine: {wall // 60} min {wall % 60} s.")
