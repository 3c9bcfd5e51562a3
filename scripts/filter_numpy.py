#!/usr/bin/env python3
"""The reference the filter's speed is measured against: Funnel's switching
proportional-controller particle filter (Algorithm 1 with the baseline prior), written
as one would in NumPy, vectorised over particles with a Python loop over steps.

Same model, same scales, same step order as `src/inference/filter.rs` (switch draws,
prior draws, goal and gain jitter with reflection at zero, Gaussian control likelihood,
N_eff before resampling, systematic resampling, the weighted mean and the MAP
particle); its random numbers differ, so it is compared on time and on N_eff's scale,
not digit for digit.

Input: a JSON file written by `benches/filter.rs` naming the demo's positions and
velocities (little-endian float64, steps x joints) and the run's derived scales.
Output: one JSON line with the seconds spent in the loop over steps (loading excluded).

    python3 scripts/filter_numpy.py SPEC.json PARTICLES STEPS
"""
import json
import sys
import time

import numpy as np


def run(spec, n, steps):
    d = spec["dof"]
    pos = np.fromfile(spec["positions"], dtype="<f8").reshape(-1, d)
    vel = np.fromfile(spec["velocities"], dtype="<f8").reshape(-1, d)
    steps = min(steps, len(pos))
    p = spec["switch_probability"]
    horizon = spec["horizon"]
    goal_jitter = np.asarray(spec["goal_jitter"])[:, None]
    gain_jitter = spec["gain_jitter"]
    lo, hi = np.log(spec["gain_range"][0]), np.log(spec["gain_range"][1])
    sigma = np.asarray(spec["control_noise"])
    half_inv_var = (0.5 / sigma**2)[:, None]
    log_norm = -np.sum(np.log(sigma * np.sqrt(2 * np.pi)))
    rng = np.random.default_rng(0)

    # Joint-major, as Funnel keeps them: goals[j, k].
    goals = pos[rng.integers(0, min(horizon, len(pos) - 1) + 1, n)].T.copy()
    gains = np.exp(rng.uniform(lo, hi, n))
    n_eff = np.empty(steps)
    start = time.perf_counter()
    for t in range(steps):
        theta, u = pos[t][:, None], vel[t][:, None]
        switch = rng.random(n) < p
        count = int(switch.sum())
        if count:
            last = min(t + horizon, len(pos) - 1)
            goals[:, switch] = pos[rng.integers(t, last + 1, count)].T
            gains[switch] = np.exp(rng.uniform(lo, hi, count))
        goals += goal_jitter * rng.standard_normal((d, n))
        gains = np.abs(gains + gain_jitter * rng.standard_normal(n))
        r = u - gains * (goals - theta)
        ll = -np.sum(r * r * half_inv_var, axis=0)
        top = ll.max()
        w = np.exp(ll - top)
        total = w.sum()
        n_eff[t] = total * total / np.dot(w, w)
        _log_likelihood = top + np.log(total) - np.log(n) + log_norm
        map_k = int(np.argmax(ll))
        _map = (goals[:, map_k].copy(), gains[map_k])
        _mean = (goals @ w / total, gains @ w / total)
        # Systematic resampling.
        positions = (rng.random() + np.arange(n)) * (total / n)
        ancestors = np.minimum(np.searchsorted(np.cumsum(w), positions), n - 1)
        goals = goals[:, ancestors]
        gains = gains[ancestors]
    seconds = time.perf_counter() - start
    return {
        "particles": n,
        "steps": steps,
        "seconds": seconds,
        "particle_steps_per_second": n * steps / seconds,
        "n_eff_mean": float(n_eff.mean()),
    }


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    print(json.dumps(run(spec, int(sys.argv[2]), int(sys.argv[3]))))


if __name__ == "__main__":
    main()
