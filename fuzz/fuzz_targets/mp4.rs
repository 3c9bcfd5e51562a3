//! Any bytes as a camera's MP4 video: the index read (every size checked against the
//! file), described, and its first, middle and last frames decoded (AV1 or H.264). Run
//! with `cargo +nightly fuzz run mp4 fuzz/seeds-mp4`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let scratch = std::env::temp_dir().join(format!("funnel-fuzz-mp4-{}.mp4", std::process::id()));
    funnel::log::video::exercise(data, &scratch);
});
