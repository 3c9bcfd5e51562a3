#!/usr/bin/env bash
# Regenerates fixtures/inspection.mcap byte-identically from the simulator (seed 0).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --release --quiet -- simulate inspection --seed 0 --out fixtures/inspection.mcap
sha256sum fixtures/inspection.mcap
