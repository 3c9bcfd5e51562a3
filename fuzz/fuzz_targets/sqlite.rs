//! Any bytes as a file a user names: a rosbag2 sqlite3 database (`.db3`: opening it, the
//! topics and messages tables, every bound on what they hold, the messages decoded as the
//! loader decodes them) or, where the bytes begin with an RTDE header, a UR RTDE CSV
//! recording (seeds of both in fuzz/seeds-sqlite). Run with `cargo +nightly fuzz run sqlite fuzz/corpus/sqlite`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let scratch = std::env::temp_dir().join(format!("funnel-fuzz-{}.db3", std::process::id()));
    funnel::log::exercise_sqlite(data, &scratch);
});
