#!/usr/bin/env python3
"""How stable Funnel's reading of the real SO-101 episodes is (issue 44): each episode of
../shared/real-samples/so101_pick_cube_v30 is written again as a one-episode LeRobot v2.1
dataset, as it is, resampled from 30 to 29 fps (linear interpolation), with 1% more noise
(Gaussian, 1% of each joint's travel over the episode), and with 1% of its frames lost;
each is explained and its trace compared with the original's.

usage: scripts/real-samples-stability.py FUNNEL   (needs pyarrow and numpy)
KEEP=DIR keeps the variants' datasets in DIR/epN/ to look at them.
"""
import json, os, subprocess, sys, tempfile

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

here = os.path.dirname(os.path.abspath(__file__))
src = os.path.join(here, "..", "..", "shared", "real-samples", "so101_pick_cube_v30")
funnel = sys.argv[1]
if not os.path.isdir(src):
    print(f"real samples: {src} is absent; skipped")
    sys.exit(0)
info = json.load(open(os.path.join(src, "meta", "info.json")))
table = pq.read_table(os.path.join(src, "data", "chunk-000", "file-000.parquet")).to_pydict()
state = np.array(table["observation.state"], dtype=np.float64)
stamps = np.array(table["timestamp"], dtype=np.float64)
episode = np.array(table["episode_index"])
rng = np.random.default_rng(0)


def write(root, fps, s, t):
    os.makedirs(os.path.join(root, "meta"), exist_ok=True)
    os.makedirs(os.path.join(root, "data", "chunk-000"), exist_ok=True)
    meta = {k: info[k] for k in ("robot_type", "features")}
    meta.update(codebase_version="v2.1", fps=fps, total_episodes=1, chunks_size=1000,
                data_path="data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet")
    meta["features"] = {k: v for k, v in info["features"].items() if v["dtype"] != "video"}
    json.dump(meta, open(os.path.join(root, "meta", "info.json"), "w"))
    open(os.path.join(root, "meta", "episodes.jsonl"), "w").write(json.dumps({"episode_index": 0, "length": len(t)}) + "\n")
    n = len(t)
    width = s.shape[1]
    cols = {
        "observation.state": pa.FixedSizeListArray.from_arrays(pa.array(s.astype(np.float32).ravel()), width),
        "timestamp": pa.array(t.astype(np.float32)),
        "frame_index": pa.array(np.arange(n)),
        "episode_index": pa.array(np.zeros(n, dtype=np.int64)),
        "index": pa.array(np.arange(n)),
        "task_index": pa.array(np.zeros(n, dtype=np.int64)),
    }
    pq.write_table(pa.table(cols), os.path.join(root, "data", "chunk-000", "episode_000000.parquet"))


def trace(root):
    r = subprocess.run([funnel, "run", root, "--no-save", "--json"], capture_output=True, text=True)
    if r.returncode != 0:
        return None
    run = json.loads(r.stdout)
    return [t["symbol"] for t in run["trace"]], len(run["controllers"])


same = total = 0
for e in sorted(set(episode.tolist())):
    s, t = state[episode == e], stamps[episode == e]
    t = t - t[0]
    travel = s.max(axis=0) - s.min(axis=0)
    variants = {
        "as it is": (30, s, t),
        "29 fps": (29, np.stack([np.interp(np.arange(0, t[-1], 1 / 29), t, s[:, j]) for j in range(s.shape[1])], axis=1),
                   np.arange(0, t[-1], 1 / 29)),
        "1% noise": (30, s + rng.normal(0, 1, s.shape) * 0.01 * travel, t),
        "1% frames lost": (30, np.delete(s, np.arange(50, len(t), 100), axis=0), np.delete(t, np.arange(50, len(t), 100))),
    }
    with tempfile.TemporaryDirectory() as tmp:
        if os.environ.get("KEEP"):
            tmp = os.environ["KEEP"] + f"/ep{e}"
        got = {}
        for name, (fps, vs, vt) in variants.items():
            root = os.path.join(tmp, name.replace(" ", "_").replace("%", ""))
            write(root, fps, vs, vt)
            got[name] = trace(root)
    base = got["as it is"]
    for name, g in got.items():
        if name == "as it is":
            continue
        total += 1
        ok = g is not None and base is not None and g[0] == base[0]
        same += ok
        print(f"episode {e} {name:15s} {'same' if ok else 'differs'}: {g} vs {base}")
print(f"the same trace in {same} of {total} variants")
