//! Whether the optional `../shared` folder (third-party MCAP samples, the MCAP
//! conformance files, the full PR2 description) is beside the clone: tests that need it
//! are marked ignored, with the reason, when it is not, so `cargo test` reports them as
//! skipped rather than passing them silently.
fn main() {
    println!("cargo::rustc-check-cfg=cfg(funnel_shared)");
    println!("cargo::rerun-if-changed=build.rs");
    // Not `rerun-if-changed=../shared`: a missing path reruns this on every build, and
    // every rerun rebuilds the crate. So the answer holds from the first build of a clone
    // (the tests still check at run time and say "skipped" if the folder went away).
    let dir = std::path::Path::new(&std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default())
        .join("../shared");
    if dir.is_dir() {
        println!("cargo::rustc-cfg=funnel_shared");
    }
}
