//! The dataset's symbols found by aligning the episodes' steps. Across episodes the same
//! step of a task scatters further than two of one episode's places lie apart (on the
//! shared SO-101 pick-and-place, 0.29 against 0.22 of the joints' travel), so no single
//! distance tells "the same step elsewhere" from "another step". The order of the steps
//! does: each episode's sequence of goals is aligned to a reference episode's (a global
//! alignment, Needleman-Wunsch, the cost of a pair its goals' distance), and a goal takes
//! the reference symbol it is aligned to when that is also the reference's nearest place
//! to it. Goals left over (a re-grasp, a place only some episodes visit) join the nearest
//! symbol within the scatter the aligned steps showed, or form symbols of their own.

/// Distance between two scaled goals over the joints both give.
fn distance(a: &[f64], b: &[f64]) -> f64 {
    let (sum, count) = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .fold((0.0, 0usize), |(s, c), (x, y)| (s + (x - y).powi(2), c + 1));
    if count == 0 {
        f64::INFINITY
    } else {
        sum.sqrt()
    }
}

/// Episodes searched for the reference: it is the one whose steps align to the others'
/// at least cost, and a few dozen episodes show that as well as thousands.
const REFERENCE_CANDIDATES: usize = 64;

/// Every goal's symbol, and how the symbols were found.
#[derive(Debug, Clone, PartialEq)]
pub struct Labels {
    /// Per goal, its symbol (dense, from 0).
    pub of_goal: Vec<usize>,
    /// Goals within this distance of a symbol's centre join it when no alignment placed
    /// them (the median distance between aligned steps' goals).
    pub join_within: f64,
    pub how: String,
}

/// `goals` are the episodes' symbols' goals (scaled alike); `episodes` each episode's
/// steps in order, as indices into `goals` (consecutive repeats merged), every goal
/// belonging to one episode.
pub fn labels(goals: &[&[f64]], episodes: &[Vec<usize>]) -> Labels {
    let steps: Vec<f64> = episodes
        .iter()
        .flat_map(|e| e.windows(2).map(|w| distance(goals[w[0]], goals[w[1]])))
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    let used: Vec<&Vec<usize>> = episodes.iter().filter(|e| !e.is_empty()).collect();
    if steps.is_empty() || used.len() < 2 {
        return Labels {
            of_goal: (0..goals.len()).collect(),
            join_within: 0.0,
            how: "fewer than two episodes with a step between two places: each goal is its own symbol".into(),
        };
    }
    let mut sorted = steps.clone();
    sorted.sort_by(f64::total_cmp);
    let step = crate::scoring::quantile(&sorted, 0.5);
    // A gap costs half a typical step, so two goals are paired when they are nearer than
    // a step of the task is long.
    let gap = 0.5 * step;
    // The reference: least total cost to the other candidates (the earliest on a tie).
    let candidates: Vec<usize> = (0..episodes.len())
        .filter(|&e| !episodes[e].is_empty())
        .take(REFERENCE_CANDIDATES)
        .collect();
    let reference = candidates
        .iter()
        .map(|&e| {
            let cost: f64 = candidates
                .iter()
                .filter(|&&o| o != e)
                .map(|&o| align(goals, &episodes[e], &episodes[o], gap).0)
                .sum();
            (e, cost)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
        .map(|(e, _)| e)
        .expect("two episodes with steps");
    let mut ref_goals: Vec<usize> = episodes[reference].clone();
    ref_goals.sort_unstable();
    ref_goals.dedup();
    // Votes per goal: (reference goal, distance), from every aligned pair that agrees
    // with the places.
    let mut votes: Vec<Vec<(usize, f64)>> = vec![Vec::new(); goals.len()];
    let mut aligned: Vec<f64> = Vec::new();
    for (e, steps) in episodes.iter().enumerate() {
        if e == reference || steps.is_empty() {
            continue;
        }
        let (_, pairs) = align(goals, steps, &episodes[reference], gap);
        // The reference place nearest a goal among `free` ones.
        let nearest = |g: usize, free: &dyn Fn(usize) -> bool| {
            ref_goals
                .iter()
                .copied()
                .filter(|&q| free(q))
                .map(|q| (q, distance(goals[g], goals[q])))
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                .map(|(q, _)| q)
        };
        let pairs: Vec<(usize, usize)> = pairs
            .into_iter()
            .map(|(a, b)| (steps[a], episodes[reference][b]))
            .collect();
        // A pair agrees with the places when the reference goal is the goal's nearest;
        // or its nearest but for those that other goals of this episode agree with (the
        // episode told the two apart: the wider of two near places takes the next one).
        let agreed: Vec<(usize, usize)> = pairs
            .iter()
            .copied()
            .filter(|&(g, r)| nearest(g, &|_| true) == Some(r))
            .collect();
        for &(g, r) in &pairs {
            let taken = |q: usize| agreed.iter().any(|&(h, p)| h != g && p == q);
            if nearest(g, &|q| !taken(q)) == Some(r) {
                let d = distance(goals[g], goals[r]);
                votes[g].push((r, d));
                aligned.push(d);
            }
        }
    }
    aligned.sort_by(f64::total_cmp);
    let join_within = if aligned.is_empty() {
        0.0
    } else {
        crate::scoring::quantile(&aligned, 0.5)
    };
    // Each goal's symbol: the reference's own goals are the first symbols; a voted goal
    // takes the reference goal most of its pairs named (the nearer on a tie).
    let mut label: Vec<Option<usize>> = vec![None; goals.len()];
    for (s, &r) in ref_goals.iter().enumerate() {
        label[r] = Some(s);
    }
    for (g, v) in votes.iter().enumerate() {
        if label[g].is_some() || v.is_empty() {
            continue;
        }
        let best = ref_goals
            .iter()
            .enumerate()
            .filter_map(|(s, &r)| {
                let mine: Vec<f64> = v.iter().filter(|x| x.0 == r).map(|x| x.1).collect();
                (!mine.is_empty()).then(|| {
                    (
                        s,
                        mine.len(),
                        mine.iter().copied().fold(f64::INFINITY, f64::min),
                    )
                })
            })
            .max_by(|a, b| a.1.cmp(&b.1).then(b.2.total_cmp(&a.2)).then(b.0.cmp(&a.0)));
        label[g] = best.map(|b| b.0);
    }
    // Goals no alignment placed: the nearest symbol's centre within the aligned steps'
    // scatter, else a symbol of their own (grouped among themselves the same way).
    let dim = goals.first().map_or(0, |g| g.len());
    let mut sums: Vec<Vec<(f64, usize)>> = Vec::new();
    let add = |sums: &mut Vec<Vec<(f64, usize)>>, s: usize, g: &[f64]| {
        while sums.len() <= s {
            sums.push(vec![(0.0, 0); dim]);
        }
        for (j, v) in g.iter().enumerate().filter(|(_, v)| v.is_finite()) {
            sums[s][j].0 += v;
            sums[s][j].1 += 1;
        }
    };
    for (g, l) in label.iter().enumerate() {
        if let Some(s) = l {
            add(&mut sums, *s, goals[g]);
        }
    }
    let centre = |sum: &[(f64, usize)]| -> Vec<f64> {
        sum.iter()
            .map(|&(t, n)| if n == 0 { f64::NAN } else { t / n as f64 })
            .collect()
    };
    let mut placed = 0;
    let mut own = 0;
    for g in 0..goals.len() {
        if label[g].is_some() {
            continue;
        }
        let nearest = sums
            .iter()
            .enumerate()
            .map(|(s, sum)| (s, distance(goals[g], &centre(sum))))
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        let s = match nearest {
            Some((s, d)) if d <= join_within => {
                placed += 1;
                s
            }
            _ => {
                own += 1;
                sums.len()
            }
        };
        label[g] = Some(s);
        add(&mut sums, s, goals[g]);
    }
    let voted = votes.iter().filter(|v| !v.is_empty()).count();
    Labels {
        of_goal: label.into_iter().map(|l| l.expect("every goal labelled")).collect(),
        join_within,
        how: format!(
            "steps aligned to episode {reference}'s (a gap costs half the median step, {gap:.3}); {voted} goal(s) took the symbol they aligned to, {placed} joined the nearest symbol within the aligned steps' median scatter ({join_within:.3}), {own} are symbols of their own; in units of each joint's travel over the dataset",
            reference = reference,
        ),
    }
}

/// Global alignment of two step sequences: the cost (a pair costs its goals' distance,
/// a step left unpaired `gap`) and the paired positions, in order.
fn align(goals: &[&[f64]], a: &[usize], b: &[usize], gap: f64) -> (f64, Vec<(usize, usize)>) {
    let (n, m) = (a.len(), b.len());
    let w = m + 1;
    let mut cost = vec![0.0f64; (n + 1) * w];
    for i in 0..=n {
        cost[i * w] = i as f64 * gap;
    }
    for j in 0..=m {
        cost[j] = j as f64 * gap;
    }
    let pair = |i: usize, j: usize| {
        let d = distance(goals[a[i]], goals[b[j]]);
        if d.is_finite() {
            d
        } else {
            2.0 * gap
        }
    };
    for i in 1..=n {
        for j in 1..=m {
            let diag = cost[(i - 1) * w + j - 1] + pair(i - 1, j - 1);
            let up = cost[(i - 1) * w + j] + gap;
            let left = cost[i * w + j - 1] + gap;
            cost[i * w + j] = diag.min(up).min(left);
        }
    }
    let mut pairs = Vec::new();
    let (mut i, mut j) = (n, m);
    while i > 0 && j > 0 {
        let here = cost[i * w + j];
        if here == cost[(i - 1) * w + j - 1] + pair(i - 1, j - 1) {
            pairs.push((i - 1, j - 1));
            i -= 1;
            j -= 1;
        } else if here == cost[(i - 1) * w + j] + gap {
            i -= 1;
        } else {
            j -= 1;
        }
    }
    pairs.reverse();
    (cost[n * w + m], pairs)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three episodes of one task whose steps scatter further across episodes than two
    /// of one episode's places lie apart: aligned, each step is one symbol.
    #[test]
    fn the_same_step_in_every_episode_is_one_symbol_though_it_scatters() {
        // The two nearest places lie 0.4 apart; episodes 1 and 2 are shifted 0.55.
        let places = [[0.0, 0.0], [0.4, 0.0], [2.0, 0.0], [2.0, 2.0]];
        let offsets = [[0.0, 0.0], [0.3, 0.25], [-0.25, 0.3]];
        let mut goals: Vec<Vec<f64>> = Vec::new();
        let mut episodes = Vec::new();
        for o in offsets {
            let start = goals.len();
            for p in places {
                goals.push(vec![p[0] + o[0], p[1] + o[1]]);
            }
            episodes.push((start..start + 4).collect::<Vec<_>>());
        }
        // Episode 2 also re-grasps far from every place.
        goals.push(vec![5.0, 5.0]);
        episodes[2].insert(2, goals.len() - 1);
        let refs: Vec<&[f64]> = goals.iter().map(|g| g.as_slice()).collect();
        let l = labels(&refs, &episodes);
        for e in &episodes {
            let trace: Vec<usize> = e.iter().map(|&g| l.of_goal[g]).filter(|&s| s < 4).collect();
            assert_eq!(trace, [0, 1, 2, 3], "{l:?}");
        }
        assert_eq!(
            l.of_goal[goals.len() - 1],
            4,
            "the re-grasp is its own symbol"
        );
    }

    /// An episode that takes two near steps in the other order: the alignment pairs them
    /// crosswise (cheaper than two gaps), and the places overrule it.
    #[test]
    fn swapped_steps_keep_their_own_symbols() {
        let goals: Vec<Vec<f64>> = [0.0, 1.0, 1.5, 3.0, 0.0, 1.5, 1.0, 3.0]
            .iter()
            .map(|&x| vec![x, 0.0])
            .collect();
        let refs: Vec<&[f64]> = goals.iter().map(|g| g.as_slice()).collect();
        let l = labels(&refs, &[vec![0, 1, 2, 3], vec![4, 5, 6, 7]]);
        assert_eq!(l.of_goal, [0, 1, 2, 3, 0, 2, 1, 3], "{l:?}");
    }

    #[test]
    fn alignment_pairs_in_order_and_skips_what_has_no_partner() {
        let goals: Vec<Vec<f64>> = vec![vec![0.0], vec![1.0], vec![2.0], vec![0.1], vec![2.1]];
        let refs: Vec<&[f64]> = goals.iter().map(|g| g.as_slice()).collect();
        let (cost, pairs) = align(&refs, &[0, 1, 2], &[3, 4], 0.5);
        assert_eq!(pairs, [(0, 0), (2, 1)]);
        assert!((cost - 0.7).abs() < 1e-12, "{cost}");
    }
}
