#!/usr/bin/env python3
"""Score Funnel's reading of the real recordings in ../shared/real-samples against the
labels in tests/real-labels/ (a tuning truth, made by a stated rule; never held out):
per episode the boundary precision, recall and F1 at +-1 s, segments against labelled
segments, and how many episodes of a dataset share one program (`funnel dataset`).
Skips, saying so, where ../shared is absent.

usage: scripts/real-samples-score.py FUNNEL [--json]
"""
import json, os, subprocess, sys

here = os.path.dirname(os.path.abspath(__file__))
shared = os.path.join(here, "..", "..", "shared", "real-samples")
labels_dir = os.path.join(here, "..", "tests", "real-labels")
funnel = sys.argv[1]
as_json = "--json" in sys.argv
if not os.path.isdir(shared):
    print(f"real samples: {shared} is absent; skipped")
    sys.exit(0)


def f1(found, truth, tol=1.0):
    used, hits = set(), 0
    for t in truth:
        best = min((abs(f - t), i) for i, f in enumerate(found) if i not in used) if len(used) < len(found) else None
        if best and best[0] <= tol:
            used.add(best[1])
            hits += 1
    p = hits / len(found) if found else (1.0 if not truth else 0.0)
    r = hits / len(truth) if truth else 1.0
    return p, r, (2 * p * r / (p + r) if p + r else 0.0)


rows, datasets = [], []
for name in sorted(os.listdir(labels_dir)):
    lab = json.load(open(os.path.join(labels_dir, name)))
    ds = os.path.join(shared, name[: -len(".json")])
    for ep in lab["episodes"]:
        r = subprocess.run([funnel, "run", ds, "--episode", str(ep["episode"]), "--no-save", "--json"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            rows.append({"dataset": name, "episode": ep["episode"], "error": r.stderr.strip()[-200:]})
            continue
        rec = json.loads(r.stdout)
        dt = rec["derived"]["sample_interval"]
        found = [t["start"] * dt for t in rec["trace"][1:]]
        p, rc, f = f1(found, ep["switch_times"])
        rows.append({"dataset": name, "episode": ep["episode"], "precision": p, "recall": rc, "f1": f,
                     "segments": len(rec["trace"]), "labelled_segments": len(ep["switch_times"]) + 1,
                     "controllers": rec["summary"]["controllers"], "k": rec["summary"]["k"]})
    d = subprocess.run([funnel, "dataset", ds, "--no-save", "--json"], capture_output=True, text=True)
    if d.returncode == 0:
        t = json.loads(d.stdout)["task_program"]
        datasets.append({"dataset": name, "shared_by": t["shared_by"], "of": t["of"], "task_program": t["program"]})
if as_json:
    print(json.dumps({"episodes": rows, "datasets": datasets}, indent=1))
    sys.exit(0)
print(f"{'dataset':32} {'ep':>3} {'P':>5} {'R':>5} {'F1':>5} {'segments':>9} {'labelled':>8} {'K':>3}")
for r in rows:
    if "error" in r:
        print(f"{r['dataset']:32} {r['episode']:>3} error: {r['error']}")
        continue
    print(f"{r['dataset']:32} {r['episode']:>3} {r['precision']:5.2f} {r['recall']:5.2f} {r['f1']:5.2f} "
          f"{r['segments']:>9} {r['labelled_segments']:>8} {r['k']:>3}")
ok = [r for r in rows if "f1" in r]
if ok:
    print(f"mean F1 at +-1 s: {sum(r['f1'] for r in ok) / len(ok):.2f}; segments / labelled: "
          f"{sum(r['segments'] for r in ok) / sum(r['labelled_segments'] for r in ok):.2f}")
for d in datasets:
    print(f"{d['dataset']}: one program shared by {d['shared_by']} of {d['of']} episodes ({d['task_program']})")
