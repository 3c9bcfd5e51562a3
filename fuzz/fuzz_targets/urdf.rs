//! Any text as a robot description, as a log's robot_description topic would carry it:
//! the bounds check, the parse and the chain choice must return, never panic or overflow.
//! Run with `cargo +nightly fuzz run urdf fuzz/corpus/urdf`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    funnel::robot::select::exercise(data);
});
