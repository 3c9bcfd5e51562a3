#!/usr/bin/env python3
"""Write a LeRobot v3.0 dataset of simulated episodes of one task (7 joints, minimum-jerk
reaches between six places with holds, a person's pace and tremor), then time
`funnel dataset` on it: the first call (every episode explained and stored), a second
(nothing changed: every run found in the store), and one that explains every episode
and writes the annotated copy (--annotate), with peak memory from /usr/bin/time.

usage: scripts/dataset-throughput.py FUNNEL [EPISODES=500] [SECONDS=20] [FPS=30]
needs: pyarrow (pip install pyarrow)
"""
import json, math, os, random, subprocess, sys, tempfile, time

import pyarrow as pa
import pyarrow.parquet as pq

funnel = sys.argv[1]
episodes = int(sys.argv[2]) if len(sys.argv) > 2 else 500
seconds = float(sys.argv[3]) if len(sys.argv) > 3 else 20.0
fps = float(sys.argv[4]) if len(sys.argv) > 4 else 30.0
rng = random.Random(47)
places = [[rng.uniform(-1.2, 1.2) for _ in range(7)] for _ in range(6)]
plan = [0, 1, 2, 3, 4, 5, 0]


def episode(e):
    r = random.Random(e)
    n = int(seconds * fps)
    rows, x = [], list(places[plan[0]])
    per = n // len(plan)
    for p in plan:
        goal = [g + r.gauss(0, 0.02) for g in places[p]]
        move = int(per * r.uniform(0.45, 0.65))
        start = list(x)
        for i in range(per):
            s = min(1.0, i / max(move, 1))
            b = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
            x = [a + (g - a) * b for a, g in zip(start, goal)]
            rows.append([v + r.gauss(0, 0.002) for v in x])
    while len(rows) < n:
        rows.append(list(rows[-1]))
    return rows[:n]


with tempfile.TemporaryDirectory() as tmp:
    root = os.path.join(tmp, "ds")
    os.makedirs(os.path.join(root, "meta", "episodes", "chunk-000"))
    os.makedirs(os.path.join(root, "data", "chunk-000"))
    names = [f"joint_{j + 1}" for j in range(7)]
    state, ts, ep, lengths = [], [], [], []
    for e in range(episodes):
        rows = episode(e)
        state += rows
        ts += [i / fps for i in range(len(rows))]
        ep += [e] * len(rows)
        lengths.append(len(rows))
    pq.write_table(pa.table({
        "observation.state": pa.array(state, type=pa.list_(pa.float32(), 7)),
        "timestamp": pa.array(ts, type=pa.float32()),
        "frame_index": pa.array([i for l in lengths for i in range(l)], type=pa.int64()),
        "episode_index": pa.array(ep, type=pa.int64()),
    }), os.path.join(root, "data", "chunk-000", "file-000.parquet"))
    pq.write_table(pa.table({
        "episode_index": pa.array(range(episodes), type=pa.int64()),
        "length": pa.array(lengths, type=pa.int64()),
        "data/chunk_index": pa.array([0] * episodes, type=pa.int64()),
        "data/file_index": pa.array([0] * episodes, type=pa.int64()),
    }), os.path.join(root, "meta", "episodes", "chunk-000", "file-000.parquet"))
    json.dump({
        "codebase_version": "v3.0", "robot_type": "arm7", "fps": fps, "total_episodes": episodes,
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "features": {
            "observation.state": {"dtype": "float32", "shape": [7], "names": names},
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
            "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        },
    }, open(os.path.join(root, "meta", "info.json"), "w"))
    store = os.path.join(tmp, "store")
    for call in ("first", "second", "annotate"):
        extra = ["--annotate", os.path.join(tmp, "annotated")] if call == "annotate" else []
        if call == "annotate":
            store = os.path.join(tmp, "store-annotate")  # explained and annotated in one call
        t0 = time.time()
        r = subprocess.run(["/usr/bin/time", "-v", funnel, "dataset", root, "--sessions", store, "--json"] + extra,
                           capture_output=True, text=True)
        wall = time.time() - t0
        rss = next((l.split(":")[1].strip() for l in r.stderr.splitlines() if "Maximum resident" in l), "?")
        out = json.loads(r.stdout) if r.returncode == 0 else {}
        t = out.get("task_program", {})
        print(f"{call} call: {wall:.1f} s, peak {int(rss) // 1024 if rss != '?' else '?'} MB, rc {r.returncode}, "
              f"explained {out.get('explained')}, from the store {out.get('from_store')}, "
              f"task program shared by {t.get('shared_by')} of {t.get('of')}: {t.get('program')}")
        if r.returncode != 0:
            print(r.stderr[-2000:])
