//! Scoring a run against ground truth: boundary precision and recall, the trace under
//! the best relabelling, and whether the induced programs agree.

use crate::program::induce;
use crate::truth::{TrueSegmentation, TruthSample};
use pathfinding::prelude::{kuhn_munkres, Matrix};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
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

/// The true symbol trace (consecutive repeats merged, as in found traces: a controller
/// cannot switch to itself) and the switch samples.
pub fn true_trace(truth: &[TruthSample]) -> (Vec<usize>, Vec<usize>) {
    let seg = TrueSegmentation::of_samples(truth);
    let mut trace: Vec<usize> = Vec::new();
    for &l in &seg.labels {
        if trace.last() != Some(&l) {
            trace.push(l);
        }
    }
    (trace, seg.switches)
}

/// One-to-one matching of boundaries within `tol` samples, greedily in time order.
fn match_boundaries(truth: &[usize], found: &[usize], tol: usize) -> usize {
    let mut order: Vec<(usize, usize)> = found
        .iter()
        .copied()
        .enumerate()
        .map(|(i, f)| (f, i))
        .collect();
    order.sort_unstable();
    let mut used = vec![false; found.len()];
    let mut matched = 0;
    for &b in truth {
        // Only the found boundaries within the tolerance: a binary search, then a few.
        let from = order.partition_point(|&(f, _)| f + tol < b);
        let best = order[from..]
            .iter()
            .take_while(|&&(f, _)| f <= b + tol)
            .map(|&(f, i)| (i, f))
            .filter(|(i, _)| !used[*i])
            .min_by_key(|(i, f)| (f.abs_diff(b), *i));
        if let Some((i, _)) = best {
            used[i] = true;
            matched += 1;
        }
    }
    matched
}

/// Edit distance, in O(n d) for a distance d (Ukkonen's band, doubled until the answer
/// fits inside it): near-identical traces of thousands of symbols cost little.
pub fn levenshtein(a: &[usize], b: &[usize]) -> usize {
    let mut band = 8usize;
    loop {
        if let Some(d) = banded(a, b, band) {
            return d;
        }
        if band >= a.len().max(b.len()) {
            return full_levenshtein(a, b);
        }
        band *= 2;
    }
}

/// The edit distance if it is at most `k` (cells outside |i − j| <= k are never reached
/// by such an alignment), else None.
fn banded(a: &[usize], b: &[usize], k: usize) -> Option<usize> {
    let (n, m) = (a.len(), b.len());
    if n.abs_diff(m) > k {
        return None;
    }
    const FAR: usize = usize::MAX / 2;
    let mut prev = vec![FAR; m + 1];
    let mut cur = vec![FAR; m + 1];
    for (j, p) in prev.iter_mut().enumerate().take(k.min(m) + 1) {
        *p = j;
    }
    for i in 1..=n {
        let (lo, hi) = (i.saturating_sub(k), (i + k).min(m));
        cur.iter_mut().for_each(|c| *c = FAR);
        if lo == 0 {
            cur[0] = i;
        }
        for j in lo.max(1)..=hi {
            let sub = prev[j - 1] + usize::from(a[i - 1] != b[j - 1]);
            cur[j] = sub.min(prev[j] + 1).min(cur[j - 1] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    (prev[m] <= k).then_some(prev[m])
}

fn full_levenshtein(a: &[usize], b: &[usize]) -> usize {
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

fn distinct(v: &[usize]) -> Vec<usize> {
    let mut s = v.to_vec();
    s.sort_unstable();
    s.dedup();
    s
}

/// The one-to-one map from found labels to true labels that maximises the number of
/// samples on which they agree (Kuhn-Munkres on the confusion matrix, O(K³)); found
/// labels left without a partner map to `None`. Returns the map (indexed like
/// `distinct(found)`) and the agreement it reaches.
pub fn best_assignment(found: &[usize], truth: &[usize]) -> (Vec<Option<usize>>, i64) {
    let (fl, tl) = (distinct(found), distinct(truth));
    if fl.is_empty() || tl.is_empty() {
        return (vec![None; fl.len()], 0);
    }
    let m = fl.len().max(tl.len());
    let mut overlap = vec![0i64; m * m];
    for (f, t) in found.iter().zip(truth) {
        let (i, j) = (fl.binary_search(f).unwrap(), tl.binary_search(t).unwrap());
        overlap[i * m + j] += 1;
    }
    let weights = Matrix::from_vec(m, m, overlap.clone()).expect("square matrix");
    let (total, cols) = kuhn_munkres(&weights);
    let map = (0..fl.len())
        .map(|i| (cols[i] < tl.len() && overlap[i * m + cols[i]] > 0).then(|| tl[cols[i]]))
        .collect();
    (map, total)
}

/// Label of every sample from a trace and its boundaries (the sample where each symbol
/// after the first starts).
pub fn per_sample(trace: &[usize], boundaries: &[usize], n: usize) -> Vec<usize> {
    let mut out = Vec::with_capacity(n);
    let mut k = 0;
    for i in 0..n {
        while k < boundaries.len() && boundaries[k] <= i && k + 1 < trace.len() {
            k += 1;
        }
        out.push(trace.get(k).copied().unwrap_or(usize::MAX));
    }
    out
}

/// The found trace relabelled into the truth's labels by the best sample assignment;
/// labels with no partner get fresh labels that match nothing true.
pub fn relabel(
    found_trace: &[usize],
    found_samples: &[usize],
    true_samples: &[usize],
) -> Vec<usize> {
    let fl = distinct(found_samples);
    let (map, _) = best_assignment(found_samples, true_samples);
    let fresh = true_samples.iter().copied().max().map_or(0, |m| m + 1);
    found_trace
        .iter()
        .map(|l| match fl.binary_search(l) {
            Ok(i) => map[i].unwrap_or(fresh + i),
            Err(_) => fresh + fl.len() + l,
        })
        .collect()
}

pub fn score(
    truth: &[TruthSample],
    found_trace: &[usize],
    found_boundaries: &[usize],
    tol: usize,
) -> Score {
    let (ttrace, tb) = true_trace(truth);
    let matched = match_boundaries(&tb, found_boundaries, tol);
    let precision = if found_boundaries.is_empty() {
        0.0
    } else {
        matched as f64 / found_boundaries.len() as f64
    };
    let recall = if tb.is_empty() {
        0.0
    } else {
        matched as f64 / tb.len() as f64
    };
    let f1 = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    let true_samples: Vec<usize> = truth.iter().map(|t| t.object).collect();
    let found_samples = per_sample(found_trace, found_boundaries, truth.len());
    let relabelled = relabel(found_trace, &found_samples, &true_samples);
    let edit_distance = levenshtein(&relabelled, &ttrace);
    let program_matches = !found_trace.is_empty() && induce(&relabelled) == induce(&ttrace);
    Score {
        tolerance: tol,
        true_boundaries: tb.len(),
        found_boundaries: found_boundaries.len(),
        matched,
        precision,
        recall,
        f1,
        true_controllers: distinct(&ttrace).len(),
        found_controllers: distinct(found_trace).len(),
        true_trace_len: ttrace.len(),
        trace_len: found_trace.len(),
        edit_distance,
        program_matches,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Every injective map of found labels to true labels (or to nothing), by brute force.
    fn brute_force_agreement(found: &[usize], truth: &[usize]) -> i64 {
        let (fl, tl) = (distinct(found), distinct(truth));
        fn go(
            i: usize,
            fl: &[usize],
            tl: &[usize],
            used: &mut Vec<bool>,
            map: &mut Vec<Option<usize>>,
            f: &[usize],
            t: &[usize],
        ) -> i64 {
            if i == fl.len() {
                return f
                    .iter()
                    .zip(t)
                    .filter(|(a, b)| map[fl.binary_search(a).unwrap()] == Some(**b))
                    .count() as i64;
            }
            map[i] = None;
            let mut best = go(i + 1, fl, tl, used, map, f, t);
            for j in 0..tl.len() {
                if !used[j] {
                    used[j] = true;
                    map[i] = Some(tl[j]);
                    best = best.max(go(i + 1, fl, tl, used, map, f, t));
                    used[j] = false;
                }
            }
            map[i] = None;
            best
        }
        go(
            0,
            &fl,
            &tl,
            &mut vec![false; tl.len()],
            &mut vec![None; fl.len()],
            found,
            truth,
        )
    }

    #[test]
    fn banded_edit_distance_equals_the_full_one() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        for _ in 0..500 {
            let n = rng.gen_range(0..60);
            let a: Vec<usize> = (0..n).map(|_| rng.gen_range(0..4)).collect();
            let mut b = a.clone();
            for _ in 0..rng.gen_range(0..30) {
                match rng.gen_range(0..3) {
                    0 if !b.is_empty() => {
                        let i = rng.gen_range(0..b.len());
                        b.remove(i);
                    }
                    1 => {
                        let i = rng.gen_range(0..=b.len());
                        b.insert(i, rng.gen_range(0..4));
                    }
                    _ if !b.is_empty() => {
                        let i = rng.gen_range(0..b.len());
                        b[i] = rng.gen_range(0..4);
                    }
                    _ => {}
                }
            }
            assert_eq!(levenshtein(&a, &b), full_levenshtein(&a, &b), "{a:?} {b:?}");
        }
    }

    #[test]
    fn assignment_matches_brute_force_on_small_cases() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        for case in 0..300 {
            let n = rng.gen_range(1..40);
            let (kf, kt) = (rng.gen_range(1..6), rng.gen_range(1..6));
            let truth: Vec<usize> = (0..n).map(|_| rng.gen_range(0..kt)).collect();
            // Found labels mostly follow the truth through a hidden permutation.
            let perm: Vec<usize> = (0..kt).map(|i| (i * 3 + case) % kf.max(1)).collect();
            let found: Vec<usize> = truth
                .iter()
                .map(|&t| {
                    if rng.gen_bool(0.7) {
                        perm[t]
                    } else {
                        rng.gen_range(0..kf)
                    }
                })
                .collect();
            let (map, total) = best_assignment(&found, &truth);
            assert_eq!(total, brute_force_agreement(&found, &truth), "case {case}");
            let fl = distinct(&found);
            let agree = found
                .iter()
                .zip(&truth)
                .filter(|(f, t)| map[fl.binary_search(f).unwrap()] == Some(**t))
                .count();
            assert_eq!(
                agree as i64, total,
                "case {case}: the map reaches the total"
            );
        }
    }

    #[test]
    fn relabelled_trace_reaches_the_true_program() {
        // True trace 0 1 2 1 0 over 50 samples each; found labels are permuted.
        let truth: Vec<TruthSample> = [0usize, 1, 2, 1, 0]
            .iter()
            .enumerate()
            .flat_map(|(seg, &o)| {
                (0..50).map(move |i| TruthSample {
                    sample: seg * 50 + i,
                    segment: seg,
                    object: o,
                    gain: 1.0,
                })
            })
            .collect();
        let s = score(&truth, &[7, 3, 5, 3, 7], &[50, 101, 150, 199], 3);
        assert_eq!(s.edit_distance, 0);
        assert!(s.program_matches);
        assert_eq!((s.matched, s.true_boundaries), (4, 4));
        let s = score(&truth, &[7, 3, 5, 3, 5], &[50, 101, 150, 199], 3);
        assert_eq!(s.edit_distance, 1);
        assert!(!s.program_matches);
    }

    #[test]
    fn scoring_a_long_trace_is_fast_enough_to_run_in_a_test() {
        // 20 labels and 6,000 symbols: brute force over relabellings would never end.
        let labels: Vec<usize> = (0..6_000).map(|i| (i * 7 + i / 3) % 20).collect();
        let mut truth = Vec::new();
        let mut seg = 0;
        for (k, &o) in labels.iter().enumerate() {
            if k > 0 && o == labels[k - 1] {
                continue;
            }
            for _ in 0..3 {
                truth.push(TruthSample {
                    sample: truth.len(),
                    segment: seg,
                    object: o,
                    gain: 1.0,
                });
            }
            seg += 1;
        }
        let (tt, tb) = true_trace(&truth);
        let found: Vec<usize> = tt.iter().map(|l| (l + 5) % 20).collect();
        let s = score(&truth, &found, &tb, 0);
        assert_eq!(s.edit_distance, 0);
        assert!(s.f1 > 0.999);
    }
}
