//! Segments grouped into controllers that share a goal: each segment reassigned to the
//! group whose shared fit explains it best, and groups merged by BIC (exactly for a few,
//! through a tree of merge costs for many).

use super::super::near::Ordered;
use super::fit::fit_shared;
use super::fit::rss_at_goal;
use super::fit::Fit;
use super::fit::Model;
use super::fit::Sums;
use nalgebra::{DMatrix, DVector};

pub(super) struct Group {
    /// The merges that made the group (see [`Merged`]); a single segment's is its index.
    tree: u32,
    members: Vec<usize>,
    pub(super) rss: f64,
    goal: Vec<f64>,
    /// Fisher information of the goal (d x d), the gains profiled out: the curvature of
    /// the group's residual sum around its goal.
    info: DMatrix<f64>,
}

/// The information a segment's fit carries about its goal: JᵀWJ for (goal, gain) with
/// the gain profiled out (Schur complement), plus a ridge so that a segment that says
/// nothing about a direction still gives an invertible matrix.
pub(super) fn segment_info(s: &Sums, fit: &Fit, w: &[f64]) -> DMatrix<f64> {
    let d = w.len();
    let k = fit.gain;
    let mut info = DMatrix::zeros(d, d);
    let mut cross = vec![0.0; d];
    let mut kk = 0.0;
    for j in 0..d {
        let g = fit.goal[j];
        info[(j, j)] = w[j] * k * k * s.n;
        cross[j] = w[j] * k * (s.n * g - s.t[j]);
        kk += w[j] * (s.n * g * g - 2.0 * g * s.t[j] + s.tt[j]);
    }
    if kk > 0.0 {
        for a in 0..d {
            for b in 0..d {
                info[(a, b)] -= cross[a] * cross[b] / kk;
            }
        }
    }
    for j in 0..d {
        info[(j, j)] += 1e-9 * w[j] * k * k * s.n.max(1.0);
    }
    info
}

/// A segment's sums moved by whole turns on continuous joints so that its goal sits by
/// `anchor` (borrowed when no move is needed).
pub(super) fn aligned_to<'s>(
    s: &'s Sums,
    own_goal: &[f64],
    anchor: &[f64],
    continuous: &[bool],
) -> std::borrow::Cow<'s, Sums> {
    let tau = std::f64::consts::TAU;
    let mut out = std::borrow::Cow::Borrowed(s);
    for (j, &c) in continuous.iter().enumerate() {
        if c {
            let turns = ((anchor[j] - own_goal[j]) / tau).round();
            if turns != 0.0 {
                out = std::borrow::Cow::Owned(out.shifted(j, turns * tau));
            }
        }
    }
    out
}

/// The exact shared-goal fit of these segments, from `anchor`: (rss, goal).
pub(super) fn shared_rss(
    members: &[usize],
    sums: &[Sums],
    fits: &[Fit],
    model: &Model,
    continuous: &[bool],
    anchor: &[f64],
) -> (f64, Vec<f64>) {
    let all: Vec<std::borrow::Cow<Sums>> = members
        .iter()
        .map(|&m| aligned_to(&sums[m], &fits[m].goal, anchor, continuous))
        .collect();
    let refs: Vec<&Sums> = all.iter().map(|c| c.as_ref()).collect();
    let (rss, _, goal) = fit_shared(&refs, &model.w, model.k_min, anchor);
    (rss, goal)
}

/// `b`'s goal moved by whole turns onto `a`'s on continuous joints.
pub(super) fn turned_onto(a: &[f64], b: &[f64], continuous: &[bool]) -> Vec<f64> {
    let tau = std::f64::consts::TAU;
    (0..a.len())
        .map(|j| {
            if continuous.get(j) == Some(&true) {
                b[j] + ((a[j] - b[j]) / tau).round() * tau
            } else {
                b[j]
            }
        })
        .collect()
}

/// Groups up to this many are all weighed for every segment when reassigning.
pub(super) const REASSIGN_ALL_UP_TO: usize = 64;

/// Only near pairs are tried (by goal distance in noise units), which keeps long demos
/// with thousands of segments tractable.
pub(super) const NEAREST: usize = 12;

/// Greedy merging can put a segment in the wrong group early on: move each segment to
/// the group whose goal explains it best (with its own best gain), as K-means
/// reassigns points, then refit the groups that changed; until none moves.
pub(super) fn reassign(
    groups: &mut Vec<Group>,
    sums: &[Sums],
    fits: &[Fit],
    infos: &[DMatrix<f64>],
    model: &Model,
    continuous: &[bool],
) {
    let any_continuous = continuous.iter().any(|&c| c);
    for _ in 0..5 {
        // With many groups (a log the proportional model cuts into thousands of pieces),
        // each segment is weighed against the nearest groups to its own goal only, as the
        // merging above was: the far ones never fit it better.
        let index = (groups.len() > REASSIGN_ALL_UP_TO).then(|| {
            super::super::near::NearIndex::new(
                groups.iter().map(|g| g.goal.clone()).collect(),
                &model.w,
                continuous,
            )
        });
        let visits: Vec<(usize, usize)> = groups
            .iter()
            .enumerate()
            .flat_map(|(gi, g)| g.members.iter().map(move |&seg| (gi, seg)))
            .collect();
        let groups_ref = &*groups;
        let destination = |&(gi, seg): &(usize, usize)| -> usize {
            // On continuous joints the segment's own angle decides the turn.
            let own: Vec<f64> = sums[seg]
                .t
                .iter()
                .map(|t| t / sums[seg].n.max(1.0))
                .collect();
            let mut turned = vec![0.0; own.len()];
            let mut cost = |h: &Group| {
                let goal: &[f64] = if any_continuous {
                    turned = turned_onto(&own, &h.goal, continuous);
                    &turned
                } else {
                    &h.goal
                };
                rss_at_goal(&sums[seg], goal, &model.w, model.k_min).0
            };
            let here = cost(&groups_ref[gi]);
            let candidates: Vec<usize> = match &index {
                None => (0..groups_ref.len()).collect(),
                Some(index) => {
                    let mut c = index.nearest(&fits[seg].goal, NEAREST, None);
                    c.push(gi);
                    c.sort_unstable();
                    c.dedup();
                    c
                }
            };
            let best = candidates
                .into_iter()
                .map(|hi| {
                    (
                        hi,
                        if hi == gi {
                            here
                        } else {
                            cost(&groups_ref[hi])
                        },
                    )
                })
                .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
                .expect("a group");
            // Only a clear improvement moves a segment, so ties never oscillate.
            if best.1 < here - 1e-9 * (1.0 + here.abs()) {
                best.0
            } else {
                gi
            }
        };
        use rayon::prelude::*;
        let to: Vec<usize> = visits
            .par_iter()
            .with_min_len(64)
            .map(destination)
            .collect();
        let mut moved = false;
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); groups.len()];
        for (&(gi, seg), &to) in visits.iter().zip(&to) {
            moved |= to != gi;
            members[to].push(seg);
        }
        if !moved {
            break;
        }
        let mut next = Vec::new();
        for (g, m) in groups.iter().zip(members) {
            if m.is_empty() {
                continue;
            }
            let (rss, goal) = shared_rss(&m, sums, fits, model, continuous, &g.goal);
            let info = m
                .iter()
                .fold(DMatrix::zeros(goal.len(), goal.len()), |acc, &i| {
                    acc + &infos[i]
                });
            next.push(Group {
                tree: NO_TREE,
                members: m,
                rss,
                goal,
                info,
            });
        }
        *groups = next;
    }
}

/// What a merge of two groups into one goal may cost (in log-likelihood units) and still
/// be taken: the BIC penalty of a goal's d parameters, or, for groups of many visits,
/// one unit per goal coordinate per visit, whichever is larger. With hard assignments
/// the best split of one goal's many visits always looks better by a margin that grows
/// with the number of visits (the classification likelihood's known bias towards more
/// clusters); two goals that a single visit cannot tell apart are one controller.
pub(super) fn merge_allowance(d: f64, visits: usize, penalty: f64) -> f64 {
    (0.5 * d * penalty).max(0.5 * d * visits as f64)
}

/// The candidate merges of the grouping: each pair's BIC change, the best first (ties:
/// the lower pair), and each group's partners, so that a merge finds its pairs at once.
pub(super) struct Pairs {
    gain: std::collections::BTreeMap<(usize, usize), f64>,
    by_gain: std::collections::BTreeSet<(Ordered, (usize, usize))>,
    partners: Vec<Vec<usize>>,
}

impl Pairs {
    fn new(groups: usize) -> Self {
        Pairs {
            gain: Default::default(),
            by_gain: Default::default(),
            partners: vec![Vec::new(); groups],
        }
    }
    fn insert(&mut self, key: (usize, usize), g: f64) {
        if let Some(old) = self.gain.insert(key, g) {
            self.by_gain.remove(&(Ordered(old), key));
        } else {
            self.partners[key.0].push(key.1);
            self.partners[key.1].push(key.0);
        }
        self.by_gain.insert((Ordered(g), key));
    }
    fn best(&self) -> Option<((usize, usize), f64)> {
        self.by_gain.first().map(|&(g, key)| (key, g.0))
    }
    /// Remove every pair with `a` or `b` in it; the other groups of those pairs, but for
    /// `a` and `b` themselves.
    fn take_involving(&mut self, a: usize, b: usize) -> Vec<usize> {
        let mut out = Vec::new();
        for x in [a, b] {
            for y in std::mem::take(&mut self.partners[x]) {
                let key = (x.min(y), x.max(y));
                if let Some(g) = self.gain.remove(&key) {
                    self.by_gain.remove(&(Ordered(g), key));
                    if y != a && y != b {
                        out.push(y);
                    }
                }
            }
        }
        out
    }
}

/// Merges of small groups are fitted exactly; beyond this many visits, by the quadratic
/// (information) approximation of each group's residual around its goal, which costs
/// O(d³) whatever the groups' sizes, so long demos stay linear in length.
pub(super) const EXACT_UP_TO: usize = 24;

/// What fitting a merge of two groups needs: the segments' sums and fits, the model and
/// which joints are continuous.
pub(super) struct Merging<'a> {
    sums: &'a [Sums],
    fits: &'a [Fit],
    model: &'a Model<'a>,
    continuous: &'a [bool],
    merged: &'a Merged,
}

/// A group made by reassignment, not by merges: never merged again.
pub(super) const NO_TREE: u32 = u32::MAX;

/// Merged fits kept at most: beyond, fits are made again. About a hundred bytes each, so
/// tens of megabytes at worst; the slowest tuning demo (065-z1-mixed-469hz) keeps 37,644.
pub(super) const MERGED_KEPT: usize = 1 << 19;

/// The fits of merges already made, kept across the groupings of one segmentation. A
/// group's goal and residual depend only on the merges that made it (its tree: which
/// two groups, in which order), not on the evidence scale a grouping weighs them by, so
/// each grouping after the first finds most of its merges' fits here.
#[derive(Default)]
pub(super) struct Merged {
    inner: std::sync::Mutex<MergedInner>,
    /// The pairs of single segments the groupings start from.
    first_keys: std::sync::OnceLock<Vec<(usize, usize)>>,
}

#[derive(Default)]
pub(super) struct MergedInner {
    /// The tree made by merging tree b into tree a.
    trees: std::collections::HashMap<(u32, u32), u32>,
    /// That merge's residual and goal.
    fits: std::collections::HashMap<(u32, u32), (f64, Vec<f64>)>,
}

impl Merged {
    fn fit(&self, a: u32, b: u32) -> Option<(f64, Vec<f64>)> {
        if a == NO_TREE || b == NO_TREE {
            return None;
        }
        self.inner.lock().ok()?.fits.get(&(a, b)).cloned()
    }
    fn keep(&self, a: u32, b: u32, fit: (f64, &[f64])) {
        if a == NO_TREE || b == NO_TREE {
            return;
        }
        if let Ok(mut inner) = self.inner.lock() {
            if inner.fits.len() < MERGED_KEPT {
                inner.fits.insert((a, b), (fit.0, fit.1.to_vec()));
            }
        }
    }
    /// The tree of b merged into a; new trees are numbered after `first_free`.
    fn tree(&self, a: u32, b: u32, first_free: u32) -> u32 {
        if a == NO_TREE || b == NO_TREE {
            return NO_TREE;
        }
        let Ok(mut inner) = self.inner.lock() else {
            return NO_TREE;
        };
        let next = first_free + inner.trees.len() as u32;
        *inner.trees.entry((a, b)).or_insert(next)
    }
}

impl Merging<'_> {
    /// The merged group's residual, goal and information.
    fn merged_fit(&self, a: &Group, b: &Group) -> (f64, Vec<f64>, DMatrix<f64>) {
        let info = &a.info + &b.info;
        if let Some((rss, goal)) = self.merged.fit(a.tree, b.tree) {
            return (rss, goal, info);
        }
        let (rss, goal) = self.fresh_fit(a, b, &info);
        self.merged.keep(a.tree, b.tree, (rss, &goal));
        (rss, goal, info)
    }

    fn fresh_fit(&self, a: &Group, b: &Group, info: &DMatrix<f64>) -> (f64, Vec<f64>) {
        let gb = turned_onto(&a.goal, &b.goal, self.continuous);
        let rhs = &a.info * DVector::from_column_slice(&a.goal)
            + &b.info * DVector::from_column_slice(&gb);
        let goal: Vec<f64> = match info.clone().lu().solve(&rhs) {
            Some(g) => g.iter().copied().collect(),
            None => a.goal.clone(),
        };
        if a.members.len() + b.members.len() <= EXACT_UP_TO {
            let members: Vec<usize> = a.members.iter().chain(&b.members).copied().collect();
            let (rss, goal) = shared_rss(
                &members,
                self.sums,
                self.fits,
                self.model,
                self.continuous,
                &goal,
            );
            return (rss, goal);
        }
        let diff = DVector::from_iterator(a.goal.len(), a.goal.iter().zip(&gb).map(|(x, y)| x - y));
        // (I_a⁻¹ + I_b⁻¹)⁻¹ = I_a (I_a + I_b)⁻¹ I_b
        let cost = match info.clone().lu().solve(&(&b.info * &diff)) {
            Some(x) => (diff.transpose() * &a.info * x)[(0, 0)].max(0.0),
            None => f64::INFINITY,
        };
        (a.rss + b.rss + cost, goal)
    }

    /// The change in BIC a merge makes (negative: the merge is worth it).
    fn gain_of(&self, x: &Group, y: &Group) -> f64 {
        let d = self.model.w.len() as f64;
        let (rss, _, _) = self.merged_fit(x, y);
        self.model.evidence * 0.5 * (rss - x.rss - y.rss)
            - merge_allowance(d, x.members.len() + y.members.len(), self.model.penalty)
    }

    fn bic(&self, alive: &[Option<Group>], count: usize) -> f64 {
        let d = self.model.w.len() as f64;
        self.model.evidence * 0.5 * alive.iter().flatten().map(|g| g.rss).sum::<f64>()
            + 0.5 * d * count as f64 * self.model.penalty
    }

    /// Each group's pairs with its nearest groups, and their BIC change.
    fn first_pairs(&self, alive: &[Option<Group>], near: &super::super::near::NearIndex) -> Pairs {
        use rayon::prelude::*;
        let mut pairs = Pairs::new(alive.len());
        // The single segments' goals are the same in every grouping: so are their pairs.
        let keys = self.merged.first_keys.get_or_init(|| {
            let mut keys: Vec<(usize, usize)> = (0..alive.len())
                .into_par_iter()
                .with_min_len(64)
                .flat_map_iter(|a| {
                    near.nearest(near.goal(a), NEAREST, Some(a))
                        .into_iter()
                        .map(move |b| (a.min(b), a.max(b)))
                })
                .collect();
            keys.sort_unstable();
            keys.dedup();
            keys
        });
        let gains: Vec<f64> = keys
            .par_iter()
            .with_min_len(16)
            .map(|key| {
                self.gain_of(
                    alive[key.0].as_ref().unwrap(),
                    alive[key.1].as_ref().unwrap(),
                )
            })
            .collect();
        for (&key, g) in keys.iter().zip(gains) {
            pairs.insert(key, g);
        }
        pairs
    }

    /// Merge b into a, then refit every pair that involved a or b against the merged
    /// group, and give it its own nearest neighbours.
    fn merge(
        &self,
        alive: &mut [Option<Group>],
        near: &mut super::super::near::NearIndex,
        pairs: &mut Pairs,
        (a, b): (usize, usize),
    ) {
        let gb = alive[b].take().expect("alive");
        let (rss, goal, info) = self.merged_fit(alive[a].as_ref().unwrap(), &gb);
        let ga = alive[a].as_mut().unwrap();
        ga.tree = self.merged.tree(ga.tree, gb.tree, self.sums.len() as u32);
        ga.members.extend(gb.members);
        ga.rss = rss;
        ga.goal = goal.clone();
        ga.info = info;
        near.remove(b);
        near.set(a, goal);
        let mut partners = pairs.take_involving(a, b);
        // Those, and the merged group's own nearest, but only the nearest of them all:
        // far groups were never going to merge with it, and refitting them all would make
        // the cost grow with the square of the number of visits.
        partners.extend(near.nearest(near.goal(a), NEAREST, Some(a)));
        partners.sort_unstable();
        partners.dedup();
        let merged = alive[a].as_ref().unwrap();
        partners.sort_by(|&x, &y| {
            near.distance(&merged.goal, &alive[x].as_ref().unwrap().goal)
                .total_cmp(&near.distance(&merged.goal, &alive[y].as_ref().unwrap().goal))
                .then(x.cmp(&y))
        });
        partners.truncate(NEAREST);
        for x in partners {
            let key = (a.min(x), a.max(x));
            let g = self.gain_of(
                alive[key.0].as_ref().unwrap(),
                alive[key.1].as_ref().unwrap(),
            );
            pairs.insert(key, g);
        }
    }
}

/// Agglomerative grouping of segments into shared-goal controllers: merge the pair that
/// lowers BIC most until no merge lowers it.
pub(super) fn group(
    sums: &[Sums],
    fits: &[Fit],
    model: &Model,
    continuous: &[bool],
    merged: &Merged,
    tell: super::super::Tell,
) -> (Vec<usize>, Vec<Vec<f64>>, Vec<Option<f64>>) {
    let s = sums.len();
    let merging = Merging {
        sums,
        fits,
        model,
        continuous,
        merged,
    };
    let infos: Vec<DMatrix<f64>> = sums
        .iter()
        .zip(fits)
        .map(|(s, f)| segment_info(s, f, &model.w))
        .collect();
    // Groups keep their index; merged-away ones become None.
    let mut alive: Vec<Option<Group>> = (0..s)
        .map(|i| {
            Some(Group {
                tree: i as u32,
                members: vec![i],
                rss: fits[i].rss,
                goal: fits[i].goal.clone(),
                info: infos[i].clone(),
            })
        })
        .collect();
    let mut bic = vec![None; s];
    if s > 0 {
        bic[s - 1] = Some(merging.bic(&alive, s));
    }
    let mut near = super::super::near::NearIndex::new(
        alive.iter().flatten().map(|g| g.goal.clone()).collect(),
        &model.w,
        continuous,
    );
    // Candidate pairs and their BIC change, kept between merges: a merge only changes the
    // pairs of the group it makes.
    let mut pairs = merging.first_pairs(&alive, &near);
    let mut count = alive.len();
    while count > 1 {
        let Some((pair, gain)) = pairs.best() else {
            break;
        };
        if gain >= 0.0 {
            break;
        }
        merging.merge(&mut alive, &mut near, &mut pairs, pair);
        count -= 1;
        if count.is_multiple_of(64) {
            // Most merges are done before the reassignment, whose cost is a fraction.
            tell.done(0.9 * (s - count) as f64 / s.max(1) as f64);
        }
        bic[count - 1] = Some(merging.bic(&alive, count));
    }
    // Exact fits of the groups found, then single segments moved where they fit best.
    let mut groups: Vec<Group> = alive
        .into_iter()
        .flatten()
        .map(|mut g| {
            if g.members.len() > EXACT_UP_TO {
                (g.rss, g.goal) = shared_rss(&g.members, sums, fits, model, continuous, &g.goal);
            }
            g
        })
        .collect();
    reassign(&mut groups, sums, fits, &infos, model, continuous);
    let (labels, goals) = labels_by_first_appearance(&groups, s);
    (labels, goals, bic)
}

pub(super) fn labels_by_first_appearance(
    groups: &[Group],
    segments: usize,
) -> (Vec<usize>, Vec<Vec<f64>>) {
    let mut of_segment = vec![0usize; segments];
    for (gi, g) in groups.iter().enumerate() {
        for &m in &g.members {
            of_segment[m] = gi;
        }
    }
    let mut order: Vec<usize> = Vec::new();
    for &g in &of_segment {
        if !order.contains(&g) {
            order.push(g);
        }
    }
    let labels = of_segment
        .iter()
        .map(|g| order.iter().position(|o| o == g).unwrap())
        .collect();
    let goals = order.iter().map(|&g| groups[g].goal.clone()).collect();
    (labels, goals)
}
