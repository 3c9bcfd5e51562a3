#!/usr/bin/env bash
# Interop test against real third-party ROS 2 MCAP writers and readers (Python packages
# mcap, mcap-ros2-support and rosbags, installed in a venv), and of the session store
# with pyarrow. Run by .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${FUNNEL_VENV:-${CARGO_TARGET_DIR:-target}/interop-venv}
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check "mcap==1.6.*" "mcap-ros2-support==0.6.*" "rosbags==0.11.*" numpy "pyarrow>=20,<30"
bin=${CARGO_TARGET_DIR:-target}/release/funnel
[ -x "$bin" ] || cargo build --release --quiet
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$venv/bin/python" scripts/interop.py "$bin" fixtures/inspection.mcap "$work"
"$venv/bin/python" scripts/store-interop.py "$bin" fixtures/inspection.mcap "$work"
