#!/usr/bin/env bash
# Baseline-prior figures on the bundled demo: boundary F1, K and whether the program
# matches, at N = 50, 500 and 1000 (the default) over seeds 0..9. Usage: scripts/baseline-figures.sh [LOG]
set -euo pipefail
cd "$(dirname "$0")/.."
log=${1:-fixtures/inspection.mcap}
cargo build --release --quiet
for n in 50 500 1000; do
  for seed in $(seq 0 9); do
    ./target/release/funnel run "$log" --particles "$n" --seed "$seed" --json
  done
done | python3 -c '
import json, sys, statistics as st
rows = [json.loads(l) for l in sys.stdin]
for n in (50, 500, 1000):
    rs = [r for r in rows if r["particles"] == n]
    f1 = [r["score"]["f1"] for r in rs]
    ks = [r["symbols"]["clustering"]["k"] for r in rs]
    ed = [r["score"]["edit_distance"] for r in rs]
    ok = sum(r["score"]["program_matches"] for r in rs)
    ne = [r["n_eff"]["mean"] for r in rs]
    print(f"N={n}: F1 mean {st.mean(f1):.3f} (min {min(f1):.3f}, max {max(f1):.3f}); K {ks}; "
          f"edit distance mean {st.mean(ed):.1f}; program matches {ok}/{len(rs)}; N_eff mean {st.mean(ne):.1f}")
'
