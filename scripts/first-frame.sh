#!/usr/bin/env bash
# Time from starting the workbench to its first frame, in tmux: when the screen first
# shows anything of Funnel's (the reading screen of a long log, or the workbench), and
# when the workbench itself is up ("t 0/"). Best of 3 runs each.
#   scripts/first-frame.sh [LOG]   (default: the bundled demo)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel")
[ -x "$bin" ] || cargo build --release --quiet
log=${1:-fixtures/inspection.mcap}
work=$(mktemp -d)
export TMUX_TMPDIR="$work"
trap 'tmux kill-server 2>/dev/null || true; rm -rf "$work"' EXIT
now() { date +%s.%N; }
best_first=99999 best_up=99999
for run in 1 2 3; do
  s="ff-$run"
  start=$(now)
  tmux new-session -d -s "$s" -x 160 -y 48 "FUNNEL_SESSIONS=$work/store $bin tui $log; sleep 30"
  first=""
  until tmux capture-pane -p -t "$s" | grep -q "t 0/"; do
    [ -n "$first" ] || ! tmux capture-pane -p -t "$s" | grep -qE "Funnel|reading" || first=$(now)
    sleep 0.005
  done
  up=$(now)
  [ -n "$first" ] || first=$up
  best_first=$(echo "$first - $start" | bc -l | awk -v b="$best_first" '{print ($1 < b) ? $1 : b}')
  best_up=$(echo "$up - $start" | bc -l | awk -v b="$best_up" '{print ($1 < b) ? $1 : b}')
  tmux kill-session -t "$s"
done
printf 'first frame: %.2f s; workbench up (t 0/...): %.2f s  (%s, best of 3)\n' "$best_first" "$best_up" "$log"
