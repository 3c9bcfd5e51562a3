//! Exact nearest neighbours among goals, by the grouping's distance (noise-weighted
//! squared differences, whole turns taken out on continuous joints). The grouping asks for
//! the few nearest goals of every segment and of every merged group; over thousands of
//! segments a scan of all goals each time makes the stage quadratic, so the goals are kept
//! in a k-d tree. Results are exactly those of a full scan ordered by (distance, index):
//! a box is skipped only when no point in it can be as near as the worst kept so far.
//! Goals that move (a merged group's) leave the tree for a short list that is scanned,
//! and the tree is rebuilt once that list grows.

const LEAF: usize = 16;

pub struct NearIndex {
    w: Vec<f64>,
    continuous: Vec<bool>,
    goals: Vec<Vec<f64>>,
    alive: Vec<bool>,
    live: usize,
    /// In the tree (false: moved to `loose`, or removed).
    in_tree: Vec<bool>,
    loose: Vec<usize>,
    nodes: Vec<Node>,
    order: Vec<usize>,
}

struct Node {
    lo: Vec<f64>,
    hi: Vec<f64>,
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
            loose: Vec::new(),
            nodes: Vec::new(),
            order: Vec::new(),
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

    pub fn goal(&self, i: usize) -> &[f64] {
        &self.goals[i]
    }

    pub fn remove(&mut self, i: usize) {
        if self.alive[i] {
            self.live -= 1;
        }
        self.alive[i] = false;
        self.in_tree[i] = false;
        self.loose.retain(|&x| x != i);
    }

    /// Point `i` now sits at `goal`.
    pub fn set(&mut self, i: usize, goal: Vec<f64>) {
        self.goals[i] = goal;
        if self.in_tree[i] {
            self.in_tree[i] = false;
            self.loose.push(i);
        }
        if self.loose.len() > 8 + self.live / 64 {
            self.rebuild();
        }
    }

    fn rebuild(&mut self) {
        self.loose.clear();
        self.nodes.clear();
        self.order = (0..self.goals.len()).filter(|&i| self.alive[i]).collect();
        for i in 0..self.goals.len() {
            self.in_tree[i] = self.alive[i];
        }
        if !self.order.is_empty() {
            let len = self.order.len();
            self.build(0, len);
        }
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
            lo: lo.clone(),
            hi: hi.clone(),
            start,
            end,
            children: None,
        });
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
        let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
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
        if k == 0 {
            return Vec::new();
        }
        for &i in &self.loose {
            if self.alive[i] && Some(i) != skip {
                offer(&mut best, self.distance(query, &self.goals[i]), i);
            }
        }
        if !self.nodes.is_empty() {
            let mut stack = vec![0usize];
            while let Some(id) = stack.pop() {
                let node = &self.nodes[id];
                if best.len() == k && self.bound(node, query) > best[k - 1].0 {
                    continue;
                }
                match node.children {
                    Some((l, r)) => {
                        // The nearer child last, so it is searched first.
                        let (bl, br) = (
                            self.bound(&self.nodes[l], query),
                            self.bound(&self.nodes[r], query),
                        );
                        if bl <= br {
                            stack.push(r);
                            stack.push(l);
                        } else {
                            stack.push(l);
                            stack.push(r);
                        }
                    }
                    None => {
                        for &i in &self.order[node.start..node.end] {
                            if self.in_tree[i] && Some(i) != skip {
                                offer(&mut best, self.distance(query, &self.goals[i]), i);
                            }
                        }
                    }
                }
            }
        }
        best.into_iter().map(|(_, i)| i).collect()
    }

    /// No point in `node` is nearer to `query` than this (wrapping axes count nothing),
    /// shaded down so that rounding can never skip a point that ties.
    fn bound(&self, node: &Node, query: &[f64]) -> f64 {
        let mut s = 0.0;
        for j in 0..query.len() {
            if self.continuous[j] {
                continue;
            }
            let v = if query[j] < node.lo[j] {
                node.lo[j] - query[j]
            } else if query[j] > node.hi[j] {
                query[j] - node.hi[j]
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
