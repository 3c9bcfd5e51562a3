#!/usr/bin/env bash
# End-to-end test of the workbench in tmux: start `funnel` (no arguments: the bundled
# demo), send keys (step, back, play, pause, help, run to the end, save, compare, quit),
# read the screen with capture-pane and check what it shows. Also measures the CPU the
# workbench uses while idle. Run by .ci/run; needs tmux.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${CARGO_TARGET_DIR:-target}/release/funnel")
[ -x "$bin" ] || cargo build --release --quiet
command -v tmux >/dev/null || { echo "tui-e2e: tmux is not installed" >&2; exit 1; }
work=$(mktemp -d)
session="funnel-e2e-$$"
export TMUX_TMPDIR="$work"
cleanup() { tmux kill-server 2>/dev/null || true; rm -rf "$work"; }
trap cleanup EXIT
fail() { echo "FAIL: $*" >&2; tmux capture-pane -p -t "$session" >&2 || true; exit 1; }
screen() { tmux capture-pane -p -t "$session"; }
# Wait up to $2 seconds (default 20) for the screen to show $1.
expect() {
  local deadline=$((SECONDS + ${2:-20}))
  until screen | grep -qF -- "$1"; do
    [ $SECONDS -lt $deadline ] || fail "the screen never showed '$1'"
    sleep 0.1
  done
  echo "ok   $1"
}

tmux new-session -d -s "$session" -x 200 -y 60 "FUNNEL_SESSIONS=$work/store $bin; echo funnel-exited-\$?; sleep 60"
expect "t 0/4597"
tmux send-keys -t "$session" l
expect "t 1/4597"
tmux send-keys -t "$session" ']'
expect "t 101/4597"
tmux send-keys -t "$session" h
expect "t 100/4597"
tmux send-keys -t "$session" Space
expect "▶ playing"
sleep 1
tmux send-keys -t "$session" Space
expect "paused"
t1=$(screen | grep -oE 't [0-9]+/4597' | head -1)
[ "$t1" != "t 100/4597" ] || fail "playing did not advance"
sleep 1
t2=$(screen | grep -oE 't [0-9]+/4597' | head -1)
[ "$t1" = "$t2" ] || fail "still moving after pause ($t1 then $t2)"
echo "ok   paused at $t1"

# Idle: the workbench should sleep.
pid=$(pgrep -f "^$bin\$" | head -1)
ticks() { awk '{print $14 + $15}' "/proc/$pid/stat"; }
before=$(ticks); sleep 5; after=$(ticks)
hz=$(getconf CLK_TCK)
echo "idle CPU over 5 s: $((after - before)) ticks of 1/$hz s"
[ $((after - before)) -le $((hz / 10)) ] || fail "idle CPU $((after - before)) ticks in 5 s"

tmux send-keys -t "$session" '?'
expect "step back 1 (exactly)"
expect "in the compare view"
tmux send-keys -t "$session" q
expect "space run/pause"
# Esc on the main screen never quits: it says how to.
tmux send-keys -t "$session" Escape
expect "Esc closes views and prompts; q quits"
echo "ok   Esc does not quit"
tmux send-keys -t "$session" G
expect "t 4597/4597 (45.96 s) done" 60
expect "palindrome([0, 1, 2, 3, 4])"
expect "clusters: K = 5 of 65 controllers"
tmux send-keys -t "$session" n
tmux send-keys -t "$session" g
expect "t 0/4597"
tmux send-keys -t "$session" n
expect "symbol 0 at trace position 1/65"
tmux send-keys -t "$session" G
expect "done"
tmux send-keys -t "$session" s
expect "saved run"
tmux send-keys -t "$session" c
expect "1 of 1 runs"
tmux send-keys -t "$session" q
expect "space run/pause"
tmux send-keys -t "$session" q
expect "funnel-exited-0"
screen | grep -q "N_eff" && fail "the workbench's screen was left behind"
echo "ok   quit restores the terminal"

# Following a recording: the writer starts after the workbench, which waits for it; the
# cursor stays with the newest step, h steps back and stays, f goes back to live, and
# once the writer closes the file the run is the finished log's.
tmux kill-session -t "$session"
live="$work/live.mcap"
tmux new-session -d -s "$session" -x 200 -y 60 "FUNNEL_SESSIONS=$work/store $bin tui --follow $live; echo funnel-exited-\$?; sleep 60"
expect "waiting for the recorder to create the file"
"$bin" simulate inspection --out "$live" --realtime --speed 4 >"$work/writer.log" 2>&1 &
writer=$!
expect "LIVE: explained to" 30
tmux send-keys -t "$session" '['
expect "(f: back to live)"
tmux send-keys -t "$session" s
expect "still recording: the run can be saved"
tmux send-keys -t "$session" f
expect "LIVE: explained to"
wait "$writer" || fail "the writer failed: $(cat "$work/writer.log")"
expect "the recording is closed" 60
expect "t 4597/4597 (45.96 s) done" 60
expect "palindrome([0, 1, 2, 3, 4])"
tmux send-keys -t "$session" s
expect "saved run"
tmux send-keys -t "$session" q
expect "funnel-exited-0"
echo "ok   following a recording"

# Without a terminal, `funnel` says what to run instead.
if out=$("$bin" </dev/null 2>&1 | cat); then :; fi
echo "$out" | grep -q "funnel run" || fail "no-terminal message: $out"
echo "ok   without a terminal: $out"
echo "tui-e2e: all checks passed"
