//! The one pool that runs many jobs at once (`funnel eval`, `funnel sweep`).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Run `work(i)` for every `i < count` on up to `threads` threads, taking the next index
/// as each finishes; `finished(i, &result)` is called as each one ends (from its thread).
/// Results come back in index order, whatever order they finished in.
pub fn run_all<T: Send>(
    count: usize,
    threads: usize,
    work: impl Fn(usize) -> T + Sync,
    finished: impl Fn(usize, &T) + Sync,
) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<T>>> = Mutex::new((0..count).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, count.max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= count {
                    break;
                }
                let r = work(i);
                finished(i, &r);
                results.lock().unwrap()[i] = Some(r);
            });
        }
    });
    results
        .into_inner()
        .unwrap()
        .into_iter()
        .map(|r| r.expect("every index was run"))
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn results_in_order_and_every_one_reported() {
        let seen = std::sync::Mutex::new(Vec::new());
        let out = super::run_all(50, 4, |i| i * i, |i, r| seen.lock().unwrap().push((i, *r)));
        assert_eq!(out, (0..50).map(|i| i * i).collect::<Vec<_>>());
        let mut seen = seen.into_inner().unwrap();
        seen.sort();
        assert_eq!(seen.len(), 50);
        assert!(seen.iter().all(|&(i, r)| r == i * i));
    }
}
