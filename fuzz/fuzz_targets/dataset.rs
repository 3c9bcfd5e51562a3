//! Any bytes as a LeRobot dataset's Parquet file (a v2.1 episode's frames, or a v3.0
//! episodes table): listing, describing, loading and hashing it as `info` and `run` do.
//! polars reads the file: a damaged one must be an error, never a crash. Run with
//! `cargo +nightly fuzz run dataset fuzz/corpus/dataset`.
#![no_main]
use libfuzzer_sys::fuzz_target;

/// Well-formed frames for the v3.0 layout, whose episodes table is the fuzzed file.
const FRAMES: &[u8] = include_bytes!("../seeds-dataset/frames-v21.parquet");

fuzz_target!(|data: &[u8]| {
    let scratch = std::env::temp_dir().join(format!("funnel-fuzz-dataset-{}", std::process::id()));
    funnel::log::lerobot::exercise(data, FRAMES, &scratch);
});
