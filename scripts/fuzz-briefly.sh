#!/usr/bin/env bash
# A short cargo-fuzz run of the log loader and CDR decoding (fuzz/fuzz_targets/load.rs),
# of rosbag2 sqlite3 databases and UR RTDE CSV files (fuzz/fuzz_targets/sqlite.rs; seeds
# written by the rosbags Python package and by hand), of robot descriptions (fuzz/fuzz_targets/urdf.rs) and of LeRobot
# datasets' Parquet files (fuzz/fuzz_targets/dataset.rs; seeds written by pyarrow) and their MP4 videos (fuzz/fuzz_targets/mp4.rs; seeds written by PyAV), from the committed seeds. Needs a nightly toolchain; skips, saying so, without one.
# FUZZ_SECONDS sets the length (default 60); run it for hours locally.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${FUZZ_SECONDS:-60}
if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "fuzz: no nightly toolchain here; skipped"
  exit 0
fi
if ! command -v cargo-fuzz >/dev/null 2>&1; then
  cargo install cargo-fuzz --locked --quiet
fi
corpus=$(mktemp -d)
urdf_corpus=$(mktemp -d)
sqlite_corpus=$(mktemp -d)
dataset_corpus=$(mktemp -d)
mp4_corpus=$(mktemp -d)
trap 'rm -rf "$corpus" "$urdf_corpus" "$sqlite_corpus" "$dataset_corpus" "$mp4_corpus"' EXIT
cp fuzz/seeds/* "$corpus"/
cp fuzz/seeds-urdf/* "$urdf_corpus"/
cp fuzz/seeds-sqlite/* "$sqlite_corpus"/
cp fuzz/seeds-dataset/seed-* "$dataset_corpus"/
cp fuzz/seeds-mp4/* "$mp4_corpus"/
# Its own target folder: nightly with sanitizers shares nothing with the stable build.
export CARGO_TARGET_DIR=${FUZZ_TARGET_DIR:-${CARGO_TARGET_DIR:-target}-fuzz}
cd fuzz
cargo +nightly fuzz run load "$corpus" -- -max_total_time="$seconds" -rss_limit_mb=2048 -max_len=65536 2>&1 | tail -n 3
cargo +nightly fuzz run urdf "$urdf_corpus" -- -max_total_time="$(( (seconds + 1) / 2 ))" -rss_limit_mb=2048 -max_len=262144 2>&1 | tail -n 3
cargo +nightly fuzz run sqlite "$sqlite_corpus" -- -max_total_time="$(( (seconds + 1) / 2 ))" -rss_limit_mb=2048 -max_len=65536 2>&1 | tail -n 3
cargo +nightly fuzz run dataset "$dataset_corpus" -- -max_total_time="$(( (seconds + 1) / 2 ))" -rss_limit_mb=2048 -max_len=65536 2>&1 | tail -n 3
# Leaks are not counted for the MP4 target: rav1d 0.1.3 leaks 48 bytes a decoded AV1
# picture in dav1d_picture_unref (its Rav1dPicture::default allocates an Arc that the
# C-layout picture it is written into never drops): about 1 MB over 20,000 frames. Crashes
# and hangs count.
ASAN_OPTIONS=detect_leaks=0 cargo +nightly fuzz run mp4 "$mp4_corpus" -- -max_total_time="$(( (seconds + 1) / 2 ))" -rss_limit_mb=2048 -max_len=65536 -detect_leaks=0 2>&1 | tail -n 3
