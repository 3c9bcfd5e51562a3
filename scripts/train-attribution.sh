#!/usr/bin/env bash
# Regenerates fixtures/attribution.{safetensors,json}: the end-to-end network of the
# attribution prior for the bundled inspection demo. Recipe: three simulated inspection
# demos of 24 moves with the objects moved by up to 8 cm (seeds 101-103), so the network
# must find the objects in the image rather than memorise one scene; ~1,700
# image/velocity pairs (the paper's count); Adam at 1e-3 for 20 epochs, seed 0.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel" 2>/dev/null || true)
[ -x "$bin" ] || { cargo build --release --quiet; bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel"); }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
logs=()
for seed in 101 102 103; do
  "$bin" simulate inspection --seed "$seed" --moves 24 --randomize-objects 0.08 --out "$work/train-$seed.mcap" >/dev/null
  logs+=("$work/train-$seed.mcap")
done
"$bin" train "${logs[@]}" --out fixtures/attribution --epochs "${EPOCHS:-20}"
