//! Exact nearest neighbours among goals, by the grouping's distance (noise-weighted
//! squared differences, whole turns taken out on continuous joints). The grouping asks for
//! the few nearest goals of every segment and of every merged group; over thousands of
//! segments a scan of all goals each time makes the stage quadratic, so the goals are kept
//! in a k-d tree. Results are exactly those of a full scan ordered by (distance, index):
//! a box is skipped only when no point in it can be as near as the worst kept so far.
//! Goals that move (a merged group's) leave the tree for a short list that is scanned,
//! and the tree is rebuilt once that list grows, or once many points have left it.

const LEAF: usize = 16;
/// The tree is rebuilt once the points that left it pass this share of those alive.
const STALE: usize = 16;

/// An f64 ordered by `total_cmp`, for heaps and ordered sets (this search's, and the
/// grouping's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ordered(pub f64);
impl Eq for Ordered {}
impl PartialOrd for Ordered {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Ordered {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

pub struct NearIndex {
    w: Vec<f64>,
    continuous: Vec<bool>,
    goals: Vec<Vec<f64>>,
    alive: Vec<bool>,
    live: usize,
    /// In the tree (false: moved to `loose`, or removed).
    in_tree: Vec<bool>,
    /// Points removed from the tree since it was built: they still fill its leaves.
    dead_in_tree: usize,
    loose: Vec<usize>,
    nodes: Vec<Node>,
    /// Each node's box, `d` lows then `d` highs, side by side.
    boxes: Vec<f64>,
    order: Vec<usize>,
    /// The tree's points' goals in `order`, side by side, so that a leaf is read in one
    /// sweep of memory.
    packed: Vec<f64>,
}

struct Node {
    /// Points `order[start..end]`; children when not a leaf.
    start: usize,
    end: usize,
    children: Option<(usize, usize)>,
}

impl NearIndex {
    pub fn new(goals: Vec<Vec<f64>>, w: &[f64], continuous: &[bool]) -> Self {
        let n = goals.len();
        let mut idx = NearIndex {
            w: w.to_vec(),
            continuous: (0..w.len())
                .map(|j| continuous.get(j) == Some(&true))
                .collect(),
            goals,
            alive: vec![true; n],
            live: n,
            in_tree: vec![false; n],
            dead_in_tree: 0,
            loose: Vec::new(),
            nodes: Vec::new(),
            boxes: Vec::new(),
            order: Vec::new(),
            packed: Vec::new(),
        };
        idx.rebuild();
        idx
    }

    /// The grouping's distance between goals `a` and `b`.
    pub fn distance(&self, a: &[f64], b: &[f64]) -> f64 {
        (0..a.len())
            .map(|j| {
                let mut v = a[j] - b[j];
                if self.continuous[j] {
                    v -= (v / std::f64::consts::TAU).round() * std::f64::consts::TAU;
                }
                self.w[j] * v * v
            })
            .sum()
    }

    /// [`NearIndex::distance`], or `None` as soon as its running sum passes `beyond`
    /// (the terms are never negative, so the whole sum would too).
    fn distance_within(&self, a: &[f64], b: &[f64], beyond: f64) -> Option<f64> {
        // The same terms added in the same order as `distance`, so a kept value is equal.
        let mut s = 0.0;
        for j in 0..a.len() {
            let mut v = a[j] - b[j];
            if self.continuous[j] {
                v -= (v / std::f64::consts::TAU).round() * std::f64::consts::TAU;
            }
            s += self.w[j] * v * v;
            if s > beyond {
                return None;
            }
        }
        Some(s)
    }

    pub fn goal(&self, i: usize) -> &[f64] {
        &self.goals[i]
    }

    pub fn remove(&mut self, i: usize) {
        if self.alive[i] {
            self.live -= 1;
        }
        if self.in_tree[i] {
            self.dead_in_tree += 1;
        }
        self.alive[i] = false;
        self.in_tree[i] = false;
        self.loose.retain(|&x| x != i);
        self.rebuild_if_stale();
    }

    /// Point `i` now sits at `goal`.
    pub fn set(&mut self, i: usize, goal: Vec<f64>) {
        self.goals[i] = goal;
        if self.in_tree[i] {
            self.in_tree[i] = false;
            self.dead_in_tree += 1;
            self.loose.push(i);
        }
        self.rebuild_if_stale();
    }

    /// Rebuild once the points that left the tree (moved or removed) are a share of it:
    /// merges empty the dense places first, just where the searches go, and a leaf of
    /// dead points still has to be read.
    fn rebuild_if_stale(&mut self) {
        if self.loose.len() > 8 + self.live / 64 || self.dead_in_tree > 8 + self.live / STALE {
            self.rebuild();
        }
    }

    fn rebuild(&mut self) {
        self.dead_in_tree = 0;
        self.loose.clear();
        self.nodes.clear();
        self.boxes.clear();
        self.order = (0..self.goals.len()).filter(|&i| self.alive[i]).collect();
        for i in 0..self.goals.len() {
            self.in_tree[i] = self.alive[i];
        }
        if !self.order.is_empty() {
            let len = self.order.len();
            self.build(0, len);
        }
        self.packed = self
            .order
            .iter()
            .flat_map(|&i| self.goals[i].iter().copied())
            .collect();
    }

    fn build(&mut self, start: usize, end: usize) -> usize {
        let d = self.w.len();
        let (mut lo, mut hi) = (vec![f64::INFINITY; d], vec![f64::NEG_INFINITY; d]);
        for &i in &self.order[start..end] {
            for j in 0..d {
                lo[j] = lo[j].min(self.goals[i][j]);
                hi[j] = hi[j].max(self.goals[i][j]);
            }
        }
        let id = self.nodes.len();
        self.nodes.push(Node {
            start,
            end,
            children: None,
        });
        self.boxes.extend_from_slice(&lo);
        self.boxes.extend_from_slice(&hi);
        if end - start > LEAF {
            // Split the widest (weighted) non-wrapping axis at its median.
            let axis = (0..d).filter(|&j| !self.continuous[j]).max_by(|&a, &b| {
                (self.w[a].sqrt() * (hi[a] - lo[a]))
                    .total_cmp(&(self.w[b].sqrt() * (hi[b] - lo[b])))
                    .then(b.cmp(&a))
            });
            if let Some(axis) = axis.filter(|&a| hi[a] > lo[a]) {
                let mid = (start + end) / 2;
                let goals = &self.goals;
                self.order[start..end].select_nth_unstable_by(mid - start, |&x, &y| {
                    goals[x][axis].total_cmp(&goals[y][axis]).then(x.cmp(&y))
                });
                let left = self.build(start, mid);
                let right = self.build(mid, end);
                self.nodes[id].children = Some((left, right));
            }
        }
        id
    }

    /// The `k` nearest live points to `query` other than `skip`, nearest first (ties: the
    /// lower index), exactly as a full scan sorted by (distance, index) would give them.
    pub fn nearest(&self, query: &[f64], k: usize, skip: Option<usize>) -> Vec<usize> {
        if k == 0 {
            return Vec::new();
        }
        let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
        // The distance a point must not pass to be kept (any, until k are kept).
        let worst = |best: &Vec<(f64, usize)>| {
            if best.len() == k {
                best[k - 1].0
            } else {
                f64::INFINITY
            }
        };
        let offer = |best: &mut Vec<(f64, usize)>, dist: f64, i: usize| {
            if best.len() == k {
                let worst = best[k - 1];
                if dist.total_cmp(&worst.0).then(i.cmp(&worst.1)).is_ge() {
                    return;
                }
            }
            let at = best.partition_point(|&(d, j)| d.total_cmp(&dist).then(j.cmp(&i)).is_lt());
            best.insert(at, (dist, i));
            best.truncate(k);
        };
        for &i in &self.loose {
            if self.alive[i] && Some(i) != skip {
                if let Some(dist) = self.distance_within(query, &self.goals[i], worst(&best)) {
                    offer(&mut best, dist, i);
                }
            }
        }
        if !self.nodes.is_empty() {
            let d = self.w.len();
            // Best first: the box nearest the query next, each with the bound it was
            // pushed with, so that none is computed twice.
            let mut heap = std::collections::BinaryHeap::new();
            heap.push((std::cmp::Reverse(Ordered(self.bound(0, query))), 0usize));
            while let Some((std::cmp::Reverse(Ordered(bound)), id)) = heap.pop() {
                if best.len() == k && bound > best[k - 1].0 {
                    // Every box left is at least this far.
                    break;
                }
                let node = &self.nodes[id];
                match node.children {
                    Some((l, r)) => {
                        for c in [l, r] {
                            let b = self.bound(c, query);
                            if best.len() < k || b <= best[k - 1].0 {
                                heap.push((std::cmp::Reverse(Ordered(b)), c));
                            }
                        }
                    }
                    None => {
                        for at in node.start..node.end {
                            let i = self.order[at];
                            if self.in_tree[i] && Some(i) != skip {
                                let goal = &self.packed[at * d..(at + 1) * d];
                                if let Some(dist) = self.distance_within(query, goal, worst(&best))
                                {
                                    offer(&mut best, dist, i);
                                }
                            }
                        }
                    }
                }
            }
        }
        best.into_iter().map(|(_, i)| i).collect()
    }

    /// No point in node `id` is nearer to `query` than this (wrapping axes count
    /// nothing), shaded down so that rounding can never skip a point that ties.
    fn bound(&self, id: usize, query: &[f64]) -> f64 {
        let d = query.len();
        let (lo, hi) = self.boxes[2 * d * id..2 * d * (id + 1)].split_at(d);
        let mut s = 0.0;
        for j in 0..d {
            if self.continuous[j] {
                continue;
            }
            let v = if query[j] < lo[j] {
                lo[j] - query[j]
            } else if query[j] > hi[j] {
                query[j] - hi[j]
            } else {
                0.0
            };
            s += self.w[j] * v * v;
        }
        s * (1.0 - 1e-9)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(idx: &NearIndex, q: &[f64], k: usize, skip: Option<usize>) -> Vec<usize> {
        let mut all: Vec<(f64, usize)> = (0..idx.goals.len())
            .filter(|&i| idx.alive[i] && Some(i) != skip)
            .map(|i| (idx.distance(q, &idx.goals[i]), i))
            .collect();
        all.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        all.into_iter().take(k).map(|x| x.1).collect()
    }

    #[test]
    fn the_tree_gives_what_a_full_scan_gives_as_goals_move_and_go() {
        // A fixed pseudo-random cloud with repeated points (ties) and a wrapping axis.
        let mut x = 12345u64;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 11) as f64 / (1u64 << 53) as f64) * 8.0 - 4.0
        };
        let mut goals: Vec<Vec<f64>> = (0..600).map(|_| (0..4).map(|_| next()).collect()).collect();
        for i in 0..50 {
            goals[i + 100] = goals[i].clone();
        }
        let w = [1.0, 4.0, 0.25, 2.0];
        let mut idx = NearIndex::new(goals, &w, &[false, false, true, false]);
        for round in 0..300 {
            let a = (round * 7) % 600;
            if !idx.alive[a] {
                continue;
            }
            let q = idx.goal(a).to_vec();
            assert_eq!(idx.nearest(&q, 12, Some(a)), scan(&idx, &q, 12, Some(a)));
            let b = (round * 13 + 5) % 600;
            if b != a && idx.alive[b] {
                idx.remove(b);
                let moved: Vec<f64> = q.iter().map(|v| v + next() * 0.1).collect();
                idx.set(a, moved);
            }
        }
    }
}
