//! Any bytes through everything Funnel does with a log file: describe, load, and CDR
//! decoding of every message as each known ROS 2 type. Run with
//! `cargo +nightly fuzz run load fuzz/corpus/load`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    funnel::log::exercise(data);
});
