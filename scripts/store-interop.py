"""Interop of the session store and the MCAP export with third-party readers.

Runs a small sweep (both priors, several seeds) into a fresh store, then reads the store
as one Parquet dataset per table with pyarrow and checks its tables and figures against
`funnel compare --format json`; exports a run as MCAP and reads it back with the Python
mcap reader. Usage: store-interop.py FUNNEL LOG WORKDIR
"""
import glob, json, os, statistics, subprocess, sys

import pyarrow.dataset as ds
import pyarrow.parquet as pq
from mcap.reader import make_reader

funnel, log, work = sys.argv[1:4]
store = os.path.join(work, "store")
env = dict(os.environ, FUNNEL_SESSIONS=store, NO_COLOR="1")
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


def funnel_json(*args):
    out = subprocess.run([funnel, *args], capture_output=True, text=True, env=env)
    if out.returncode != 0:
        sys.exit(f"funnel {' '.join(args)} failed: {out.stderr}")
    return json.loads(out.stdout)


SEEDS = 4
sweep = funnel_json("sweep", log, "--priors", "baseline,attribution", "--seeds", f"1..{SEEDS}", "--particles", "50", "--json")
check(sweep["ran"] == 2 * SEEDS and not sweep["failures"], f"sweep ran {sweep['ran']} runs")

# Each table of every session read as one dataset, as DuckDB or Spark would.
tables = {t: ds.dataset(sorted(glob.glob(os.path.join(store, "runs", "*", f"{t}.parquet"))), format="parquet").to_table()
          for t in ["run", "steps", "controllers", "clusters", "elbow"]}
runs = tables["run"].to_pylist()
check(len(runs) == 2 * SEEDS, f"pyarrow reads {len(runs)} run rows")
check({r["prior"] for r in runs} == {"baseline", "attribution"} and all(r["schema_version"] == 1 for r in runs),
      "run rows carry prior and schema version")
steps = tables["steps"]
by_run = {}
for rid, n in zip(steps.column("run_id").to_pylist(), steps.column("n_eff").to_pylist()):
    by_run.setdefault(rid, []).append(n)
check(all(len(by_run[r["run_id"]]) == r["samples"] for r in runs), "one step row per sample of every run")
check(all(abs(statistics.fmean(by_run[r["run_id"]]) - r["n_eff_mean"]) < 1e-9 for r in runs),
      "N_eff mean of each run's steps equals its run row")
goal_lens = {len(g) for g in steps.column("map_goal").to_pylist()[:100]}
check(goal_lens == {runs[0]["dof"]}, f"MAP goal has one value per joint ({goal_lens})")
ctrl_count = {}
for rid in tables["controllers"].column("run_id").to_pylist():
    ctrl_count[rid] = ctrl_count.get(rid, 0) + 1
check(all(ctrl_count.get(r["run_id"], 0) == r["controllers"] for r in runs), "controllers table matches the run rows")
size_sum = {}
for rid, size in zip(tables["clusters"].column("run_id").to_pylist(), tables["clusters"].column("size").to_pylist()):
    size_sum[rid] = size_sum.get(rid, 0) + size
check(all(size_sum.get(r["run_id"], 0) == r["controllers"] for r in runs), "cluster sizes add up to the controllers")

# The compare table, recomputed from the Parquet rows.
cmp = funnel_json("compare", "--by", "prior", "--format", "json")
for g in cmp["groups"]:
    rows = [r for r in runs if r["prior"] == g["group"]]
    for key in ["n_eff_mean", "n_eff_max", "n_eff_min", "n_eff_iqr", "k", "program_size", "f1"]:
        vals = [float(r[key]) for r in rows]
        st = g["metrics"][key]
        sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
        check(abs(st["mean"] - statistics.fmean(vals)) < 1e-9 and abs(st["sd"] - sd) < 1e-9 and st["count"] == len(vals),
              f"compare {g['group']} {key}: {st['mean']:.4f} ± {st['sd']:.4f} agrees with pyarrow")
a = {r["seed"]: r["n_eff_mean"] for r in runs if r["prior"] == cmp["a"]}
b = {r["seed"]: r["n_eff_mean"] for r in runs if r["prior"] == cmp["b"]}
d = cmp["difference"]["n_eff_mean"]
check(d["pairs"] == SEEDS and d["a_higher"] == sum(a[s] > b[s] for s in a), "paired difference counts agree")

# MCAP export read back by the Python mcap reader, on the log's own stamps.
rid = runs[0]["run_id"]
out = os.path.join(work, "run.mcap")
subprocess.run([funnel, "export", rid, "--format", "mcap", "--out", out], check=True, env=env, capture_output=True)
stamps = pq.read_table(os.path.join(store, "runs", rid, "steps.parquet"), columns=["stamp_ns", "n_eff"]).to_pydict()
counts, first = {}, {}
with open(out, "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == "/funnel/n_eff" and counts[channel.topic] <= 3:
            v = json.loads(message.data)
            i = counts[channel.topic] - 1
            check(message.log_time == stamps["stamp_ns"][i] and abs(v["n_eff"] - stamps["n_eff"][i]) < 1e-12,
                  f"MCAP /funnel/n_eff message {i} on the log's stamp")
        first.setdefault(channel.topic, schema.encoding)
check(all(counts.get(t) == len(stamps["stamp_ns"]) for t in ["/funnel/n_eff", "/funnel/map_controller", "/funnel/symbol"]),
      f"MCAP export: one message per step on each channel {counts}")
check(set(first.values()) == {"jsonschema"}, "JSON-schema channels")
with open(log, "rb") as f:
    log_stamps = [m.log_time for _, c, m in make_reader(f).iter_messages(topics=["/joint_states"])]
check(log_stamps[:len(stamps["stamp_ns"])][:50] == stamps["stamp_ns"][:50], "step stamps are the log's joint-state stamps")

print(f"{len(failures)} failed" if failures else "store interop: all checks passed")
sys.exit(1 if failures else 0)
