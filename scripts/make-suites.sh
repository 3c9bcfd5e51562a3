#!/usr/bin/env bash
# Writes the tuning and held-out evaluation suites (42 inspection-task demos, 6 tower
# demos, 24 trajectory-controller arm demos and 24 demos made by people each) under
# suites/ (or $1).
# Method settings are chosen on suites/tuning only; suites/heldout is for reporting.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-suites}
count=${COUNT:-42}
cargo build --release --quiet
for split in tuning heldout; do
  ./target/release/funnel simulate suite --split "$split" --count "$count" --out "$out/$split"
done
