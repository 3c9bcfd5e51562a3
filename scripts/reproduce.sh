#!/usr/bin/env bash
# Regenerate every row of the reproduction table (docs/reproduction.md): the paper's
# claims, each with Funnel's figure from a fresh run. Writes OUT/reproduction.md (the
# table with this machine's figures) and each step's JSON beside it.
#   scripts/reproduce.sh [OUT=reproduce-out] [SEEDS=1..20] [SUITE=yes|no]
# SUITE=no leaves out the linear-Gaussian baseline on the 72 held-out suite demos, the
# longest step (it fits a mixture of up to 20 full-covariance components per demo).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-reproduce-out}
seeds=${2:-1..20}
suite=${3:-yes}
bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel" 2>/dev/null || true)
[ -x "$bin" ] || { cargo build --release --quiet; bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel"); }
mkdir -p "$out"
out=$(realpath "$out")
export FUNNEL_SESSIONS="$out/store" NO_COLOR=1
start=$(date +%s)
step() { echo "reproduce: $* ($(( $(date +%s) - start )) s in)" >&2; }

step "the inspection demo's program (fixtures/inspection.mcap, baseline prior, default settings)"
"$bin" run fixtures/inspection.mcap --json > "$out/inspection-run.json"
run=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["id"])' "$out/inspection-run.json")

step "linear-Gaussian models by BIC on the inspection demo (conditional Gaussian mixture)"
"$bin" baseline lgs fixtures/inspection.mcap --json > "$out/lgs-inspection.json"

step "the tower demo: controllers, per block move, and the linear-Gaussian models"
"$bin" simulate tower --out "$out/tower.mcap" > /dev/null
"$bin" run "$out/tower.mcap" --json --no-save > "$out/tower-run.json"
"$bin" baseline lgs "$out/tower.mcap" --json > "$out/lgs-tower.json"

if [ "$suite" = yes ]; then
  step "linear-Gaussian models by BIC on every held-out suite demo, beside Funnel's K"
  scripts/lgs-suite.sh "$out/lgs-suite" > /dev/null
fi

step "where the saliency goes on six held-out scenes, the robust map and the paper's"
scripts/saliency-scenes.sh "$out/saliency" > /dev/null

step "Table I and where the prior matters: both priors x N x conditions x extractions"
scripts/priors-table.sh "$out/priors" "$seeds" 4 > /dev/null

step "grounding the inspection run's symbols (keypoint and the paper's regression), 400 test scenes"
"$bin" ground "$run" --out "$out/grounding" --method both --json > "$out/grounding.json"

step "the program in 20 rearranged scenes, with each grounding and the end-to-end network alone"
"$bin" execute "$run" --grounding "$out/grounding" --scenes 20 --json > "$out/execute-scenes.json"

step "beyond the paper: the keypoint grounding in 100 rearranged scenes and 50 each of harder conditions (seeds no test uses)"
"$bin" execute "$run" --grounding "$out/grounding" --method keypoint --scenes 100 --first-seed 5000 \
  --condition rearranged --no-end-to-end --json > "$out/execute-rearranged.json"
for c in distractor brightness swapped; do
  "$bin" execute "$run" --grounding "$out/grounding" --scenes 50 --first-seed 6000 \
    --condition "$c" --no-end-to-end --json > "$out/execute-$c.json"
done

wall=$(( $(date +%s) - start ))
python3 scripts/reproduction_table.py "$out" "$wall" > "$out/reproduction.md"
cat "$out/reproduction.md"
step "done"
