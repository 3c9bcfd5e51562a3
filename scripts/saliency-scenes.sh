#!/usr/bin/env bash
# Where the end-to-end network's saliency goes on scenes it never saw: for each scene
# (the inspection demo with its objects moved by up to 8 cm; seeds 301-306 are the
# held-out set, 201-203 were the tuning set), the share of each frame's map on the
# objects, on the arm and elsewhere, for the robust map and the paper's.
# Writes OUT/saliency.md (the table) and each scene's JSON beside it.
#   scripts/saliency-scenes.sh OUT [SEEDS="301 302 303 304 305 306"] [MODEL]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: scripts/saliency-scenes.sh OUT [SEEDS] [MODEL]}
seeds=${2:-301 302 303 304 305 306}
model=${3:-}
bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel" 2>/dev/null || true)
[ -x "$bin" ] || { cargo build --release --quiet; bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel"); }
mkdir -p "$out"
out=$(realpath "$out")
for s in $seeds; do
  [ -f "$out/scene-$s.mcap" ] || "$bin" simulate inspection --seed "$s" --moves 24 --randomize-objects 0.08 \
    --out "$out/scene-$s.mcap" > /dev/null
  for m in robust paper; do
    "$bin" saliency "$out/scene-$s.mcap" --out "$out/saliency-$s-$m.mcap" --method "$m" \
      ${model:+--model "$model"} --json > "$out/saliency-$s-$m.json"
  done
done
python3 - "$out" $seeds > "$out/saliency.md" <<'PY'
import json, sys
out, seeds = sys.argv[1], sys.argv[2:]
print("| scene | robust: objects, median [quartiles], min | frames with >= 50% on objects | object the arm heads to | paper's map: objects | paper's map: arm | ms a frame (robust / paper) |")
print("|---|---|---|---|---|---|---|")
for s in seeds:
    r = json.load(open(f"{out}/saliency-{s}-robust.json"))
    p = json.load(open(f"{out}/saliency-{s}-paper.json"))
    b, q = r["budget"], p["budget"]
    o = b["objects"]
    pct = lambda x: f"{100 * x:.1f}%"
    print(f"| {s} | {pct(o['median'])} [{pct(o['q25'])} to {pct(o['q75'])}], {pct(o['min'])} "
          f"| {b['frames_objects_at_least_half']} / {r['maps']} | {pct(b['goal_object']['median'])} "
          f"| {pct(q['objects']['median'])} | {pct(q['arm']['median'])} "
          f"| {r['ms_per_frame']:.1f} / {p['ms_per_frame']:.1f} |")
PY
cat "$out/saliency.md"
