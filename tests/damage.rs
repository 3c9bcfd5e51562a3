//! Damaged files: random byte changes, deletions and insertions in a real log never
//! panic or abort; a chunk that declares an absurd size is reported by offset.

mod common;

use funnel::log::{load_demo, LoadOptions};
use funnel::sim::InspectionOptions;
use rand::{Rng, SeedableRng};

fn small_log() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.mcap");
    let opts = InspectionOptions {
        moves: 3,
        image_every: 40,
        ..Default::default()
    };
    common::simulate_to(&path, &opts);
    std::fs::read(&path).unwrap()
}

/// One random damage: overwrite, delete or insert a few bytes, or set a little-endian
/// u64 somewhere to a huge value (as a damaged length field would be).
fn damage(bytes: &[u8], rng: &mut impl Rng) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for _ in 0..rng.gen_range(1..4) {
        let at = rng.gen_range(0..b.len());
        match rng.gen_range(0..4) {
            0 => b[at] = rng.gen(),
            1 => {
                let n = rng.gen_range(1..16).min(b.len() - at);
                b.drain(at..at + n);
            }
            2 => {
                let junk: Vec<u8> = (0..rng.gen_range(1..16)).map(|_| rng.gen()).collect();
                b.splice(at..at, junk);
            }
            _ => {
                let v: u64 = rng.gen_range(1u64 << 32..u64::MAX);
                let end = (at + 8).min(b.len());
                b[at..end].copy_from_slice(&v.to_le_bytes()[..end - at]);
            }
        }
        if b.is_empty() {
            b.push(0);
        }
    }
    b
}

#[test]
fn damaged_logs_give_errors_not_panics() {
    let good = small_log();
    let cases: usize = std::env::var("FUNNEL_DAMAGE_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1500);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(2026);
    let mut errors = 0;
    for case in 0..cases {
        let bad = damage(&good, &mut rng);
        let result = std::panic::catch_unwind(|| funnel::log::exercise(&bad));
        assert!(result.is_ok(), "case {case} panicked");
        if funnel::log::load_demo_bytes(
            std::path::Path::new("x.mcap"),
            bad,
            &LoadOptions::default(),
        )
        .is_err()
        {
            errors += 1;
        }
    }
    // Most damage is caught (chunk CRCs, record framing), not silently accepted.
    assert!(
        errors * 2 > cases,
        "{errors} of {cases} damaged logs were rejected"
    );
}

#[test]
fn a_chunk_declaring_an_absurd_size_is_reported_by_offset() {
    let mut bytes = small_log();
    // The first chunk record (opcode 0x06) after the header: its body starts with
    // message_start_time, message_end_time, then uncompressed_size.
    let magic = 8;
    let mut at = magic;
    loop {
        let op = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if op == 0x06 {
            let size_at = at + 9 + 16;
            bytes[size_at..size_at + 8].copy_from_slice(&(8u64 << 60).to_le_bytes());
            break;
        }
        at += 9 + len;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge-chunk.mcap");
    std::fs::write(&path, &bytes).unwrap();
    let e = format!(
        "{:#}",
        load_demo(&path, &LoadOptions::default()).unwrap_err()
    );
    // Reaching here at all means no allocation of the declared 9e18 bytes was tried.
    let expected =
        format!("damaged chunk at byte {at}: it declares 9223372036854775808 bytes uncompressed");
    assert!(
        e.contains("huge-chunk.mcap") && e.contains(&expected),
        "{e}"
    );
    let e = format!(
        "{:#}",
        funnel::log::describe(&path, &LoadOptions::default()).unwrap_err()
    );
    assert!(e.contains(&expected), "{e}");
}
