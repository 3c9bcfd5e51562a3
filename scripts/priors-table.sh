#!/usr/bin/env bash
# Where the attribution prior matters: both priors under the default symbol extraction
# (segments) and the paper's (N_eff peaks + K-means), at N = 20, 50 and 200, over seeds,
# on the bundled demo, on demos made harder one way each (early switching, distractor
# objects, velocity noise), and on the held-out suite's demos with camera images.
# Writes OUT/priors.md (the table) and OUT/priors.json; runs are kept in OUT/store.
#   scripts/priors-table.sh OUT [SEEDS=1..20] [HELDOUT_IMAGE_DEMOS=4]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: scripts/priors-table.sh OUT [SEEDS] [HELDOUT_IMAGE_DEMOS]}
seeds=${2:-1..20}
heldout=${3:-4}
bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel" 2>/dev/null || true)
[ -x "$bin" ] || { cargo build --release --quiet; bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel"); }
mkdir -p "$out/logs"
out=$(realpath "$out")
export FUNNEL_SESSIONS="$out/store" NO_COLOR=1
logs="$out/logs"

# The conditions: one log each (the held-out demos are one condition of several logs).
cp fixtures/inspection.mcap "$logs/paper-scene.mcap"
[ -f "$logs/early-switching.mcap" ] || "$bin" simulate inspection --switch-at 0.6 --out "$logs/early-switching.mcap" >/dev/null
[ -f "$logs/distractors.mcap" ] || "$bin" simulate inspection --distractors 3 --out "$logs/distractors.mcap" >/dev/null
[ -f "$logs/velocity-noise.mcap" ] || "$bin" simulate inspection --velocity-noise 4 --out "$logs/velocity-noise.mcap" >/dev/null
if [ ! -d "$logs/heldout" ]; then
  "$bin" simulate suite --split heldout --count 42 --towers 0 --arms 0 --humans 0 --out "$logs/heldout-all" >/dev/null
  mkdir -p "$logs/heldout"
  n=0
  for f in "$logs"/heldout-all/*.mcap; do
    [ "$n" -lt "$heldout" ] || break
    if "$bin" info "$f" --json | python3 -c 'import json,sys; sys.exit(0 if any(c["schema"]=="sensor_msgs/msg/Image" for c in json.load(sys.stdin)["channels"]) else 1)'; then
      cp "$f" "$logs/heldout/"; n=$((n + 1))
    fi
  done
  rm -rf "$logs/heldout-all"
fi

declare -A where=(
  [paper-scene]="$logs/paper-scene.mcap"
  [early-switching]="$logs/early-switching.mcap"
  [distractors]="$logs/distractors.mcap"
  [velocity-noise]="$logs/velocity-noise.mcap"
  [heldout-images]="$logs/heldout"
)
conditions="paper-scene early-switching distractors velocity-noise heldout-images"
for cond in $conditions; do
  for n in 20 50 200; do
    for method in segments paper; do
      echo "priors-table: $cond, N = $n, $method extraction" >&2
      "$bin" sweep "${where[$cond]}" --priors baseline,attribution --seeds "$seeds" --particles "$n" \
        --set "segments.method=$method" --tag "priors:$cond:$method" >/dev/null
      "$bin" compare --tag "priors:$cond:$method" -N "$n" --by prior --format json \
        > "$out/compare-$cond-$n-$method.json"
    done
  done
done
python3 scripts/priors_table.py "$out" $conditions > "$out/priors.md"
cat "$out/priors.md"
