#!/usr/bin/env bash
# The linear-Gaussian baseline (conditional Gaussian mixture, K by BIC) on every demo of
# the held-out suite beside Funnel's controllers: OUT/lgs-suite.json and a summary line.
#   scripts/lgs-suite.sh OUT
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: scripts/lgs-suite.sh OUT}
bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel" 2>/dev/null || true)
[ -x "$bin" ] || { cargo build --release --quiet; bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel"); }
mkdir -p "$out"
out=$(realpath "$out")
export NO_COLOR=1
suite="$out/heldout-suite"
[ -d "$suite" ] || "$bin" simulate suite --split heldout --humans 0 --out "$suite" >/dev/null
rows="$out/lgs-suite.jsonl"
: > "$rows"
for f in "$suite"/*.mcap; do
  echo "lgs-suite: $(basename "$f")" >&2
  "$bin" baseline lgs "$f" --json > "$out/lgs.json"
  "$bin" run "$f" --json --no-save > "$out/run.json"
  python3 - "$f" "$out/lgs.json" "$out/run.json" >> "$rows" <<'PY'
import json, sys
f = sys.argv[1]
lgs, run = (json.load(open(p)) for p in sys.argv[2:4])
print(json.dumps({"log": f.rsplit("/", 1)[-1], "lgs_models": lgs["fit"]["k"],
                  "lgs_segments": len(lgs["fit"]["boundaries"]) + 1,
                  "funnel_k": run["summary"]["k"],
                  "true_controllers": (run.get("score") or {}).get("true_controllers")}))
PY
done
rm -f "$out/lgs.json" "$out/run.json"
python3 - "$rows" > "$out/lgs-suite.json" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
mean = lambda k: sum(r[k] for r in rows) / len(rows)
print(json.dumps({"demos": len(rows), "lgs_models_mean": mean("lgs_models"),
                  "funnel_k_mean": mean("funnel_k"),
                  "lgs_more_models": sum(r["lgs_models"] > r["funnel_k"] for r in rows),
                  "lgs_same_models": sum(r["lgs_models"] == r["funnel_k"] for r in rows),
                  "lgs_fewer_models": sum(r["lgs_models"] < r["funnel_k"] for r in rows),
                  "rows": rows}, indent=1))
PY
python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(f"held-out suite: {d[\"demos\"]} demos; linear-Gaussian models {d[\"lgs_models_mean\"]:.1f} on average against Funnel'"'"'s K {d[\"funnel_k_mean\"]:.1f}; more models than K on {d[\"lgs_more_models\"]}, as many on {d[\"lgs_same_models\"]}, fewer on {d[\"lgs_fewer_models\"]}")' "$out/lgs-suite.json"
