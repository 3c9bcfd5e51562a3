//! Scoring a run against the simulator's ground truth.

use crate::program::induce;
use crate::sim::TruthSample;

#[derive(Debug, Clone, serde::Serialize)]
pub struct Score {
    pub tolerance: usize,
    pub true_boundaries: usize,
    pub found_boundaries: usize,
    pub matched: usize,
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    pub true_controllers: usize,
    pub found_controllers: usize,
    pub true_trace_len: usize,
    pub trace_len: usize,
    /// Levenshtein distance to the true trace under the best relabelling.
    pub edit_distance: usize,
    /// Whether the induced program equals the true trace's program up to relabelling.
    pub program_matches: bool,
}

/// The true symbol trace (goal object per segment) and the switch samples.
pub fn true_trace(truth: &[TruthSample]) -> (Vec<usize>, Vec<usize>) {
    let mut trace = Vec::new();
    let mut boundaries = Vec::new();
    for (i, t) in truth.iter().enumerate() {
        if i == 0 || t.segment != truth[i - 1].segment {
            if i > 0 {
                boundaries.push(i);
            }
            // A controller cannot switch to itself: repeats merge, as in found traces.
            if trace.last() != Some(&t.object) {
                trace.push(t.object);
            }
        }
    }
    (trace, boundaries)
}

/// One-to-one matching of boundaries within `tol` samples, greedily in time order.
fn match_boundaries(truth: &[usize], found: &[usize], tol: usize) -> usize {
    let mut used = vec![false; found.len()];
    let mut matched = 0;
    for &b in truth {
        let best = found
            .iter()
            .enumerate()
            .filter(|(i, f)| !used[*i] && f.abs_diff(b) <= tol)
            .min_by_key(|(_, f)| f.abs_diff(b));
        if let Some((i, _)) = best {
            used[i] = true;
            matched += 1;
        }
    }
    matched
}

pub fn levenshtein(a: &[usize], b: &[usize]) -> usize {
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for i in 1..=a.len() {
        cur[0] = i;
        for j in 1..=b.len() {
            let sub = prev[j - 1] + usize::from(a[i - 1] != b[j - 1]);
            cur[j] = sub.min(prev[j] + 1).min(cur[j - 1] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// The relabelling of `found` (injective, unmatched labels kept distinct) that minimises
/// the edit distance to `truth`. Exhaustive for up to 8 labels, else by majority overlap.
pub fn best_relabelling(found: &[usize], truth: &[usize]) -> (Vec<usize>, usize) {
    let fl: Vec<usize> = {
        let mut v: Vec<usize> = found.to_vec();
        v.sort_unstable();
        v.dedup();
        v
    };
    let tl: Vec<usize> = {
        let mut v: Vec<usize> = truth.to_vec();
        v.sort_unstable();
        v.dedup();
        v
    };
    let fresh_base = tl.iter().max().map_or(0, |m| m + 1) + fl.iter().max().map_or(0, |m| m + 1);
    let apply = |map: &[Option<usize>]| -> Vec<usize> {
        found
            .iter()
            .map(|l| {
                let i = fl.binary_search(l).unwrap();
                map[i].unwrap_or(fresh_base + i)
            })
            .collect()
    };
    let mut best: (Vec<usize>, usize) = {
        let r = apply(&vec![None; fl.len()]);
        let d = levenshtein(&r, truth);
        (r, d)
    };
    if fl.len() <= 8 && tl.len() <= 8 {
        let mut map = vec![None; fl.len()];
        let mut used = vec![false; tl.len()];
        fn dfs(
            i: usize,
            map: &mut Vec<Option<usize>>,
            used: &mut Vec<bool>,
            tl: &[usize],
            eval: &mut dyn FnMut(&[Option<usize>]),
        ) {
            if i == map.len() {
                eval(map);
                return;
            }
            for t in 0..tl.len() {
                if !used[t] {
                    used[t] = true;
                    map[i] = Some(tl[t]);
                    dfs(i + 1, map, used, tl, eval);
                    used[t] = false;
                }
            }
            map[i] = None;
            dfs(i + 1, map, used, tl, eval);
        }
        let mut eval = |m: &[Option<usize>]| {
            let r = apply(m);
            let d = levenshtein(&r, truth);
            if d < best.1 {
                best = (r, d);
            }
        };
        dfs(0, &mut map, &mut used, &tl, &mut eval);
    } else {
        // Majority: each found label takes the true label it most often aligns with.
        let mut map = vec![None; fl.len()];
        let mut taken = vec![false; tl.len()];
        for (i, l) in fl.iter().enumerate() {
            let mut counts = vec![0usize; tl.len()];
            for (f, t) in found.iter().zip(truth) {
                if f == l {
                    counts[tl.binary_search(t).unwrap()] += 1;
                }
            }
            if let Some((ti, _)) = counts.iter().enumerate().filter(|(t, c)| !taken[*t] && **c > 0).max_by_key(|(_, c)| **c) {
                taken[ti] = true;
                map[i] = Some(tl[ti]);
            }
        }
        let r = apply(&map);
        let d = levenshtein(&r, truth);
        if d < best.1 {
            best = (r, d);
        }
    }
    best
}

pub fn score(truth: &[TruthSample], found_trace: &[usize], found_boundaries: &[usize], tol: usize) -> Score {
    let (ttrace, tb) = true_trace(truth);
    let matched = match_boundaries(&tb, found_boundaries, tol);
    let precision = if found_boundaries.is_empty() { 0.0 } else { matched as f64 / found_boundaries.len() as f64 };
    let recall = if tb.is_empty() { 0.0 } else { matched as f64 / tb.len() as f64 };
    let f1 = if precision + recall > 0.0 { 2.0 * precision * recall / (precision + recall) } else { 0.0 };
    let (relabelled, edit_distance) = best_relabelling(found_trace, &ttrace);
    let count = |v: &[usize]| {
        let mut s = v.to_vec();
        s.sort_unstable();
        s.dedup();
        s.len()
    };
    let program_matches = induce(&relabelled) == induce(&ttrace);
    Score {
        tolerance: tol,
        true_boundaries: tb.len(),
        found_boundaries: found_boundaries.len(),
        matched,
        precision,
        recall,
        f1,
        true_controllers: count(&ttrace),
        found_controllers: count(found_trace),
        true_trace_len: ttrace.len(),
        trace_len: found_trace.len(),
        edit_distance,
        program_matches,
    }
}
