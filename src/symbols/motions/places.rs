//! Goals grouped into places: Ward's agglomerative clustering of goals cut where the
//! next merge would join goals further apart than their own scatter, with precise
//! anchors (rests) kept apart.

/// Agglomerative (Ward) grouping of goal points, K by BIC with a variance per dimension
/// of `var` times a dispersion estimated from the groups found (visits to one goal may
/// scatter more than the floor). Returns a label per point, by first appearance.
pub fn group_goals(points: &[Vec<f64>], var: &[f64]) -> Vec<usize> {
    let n = points.len();
    if n <= 1 {
        return vec![0; n];
    }
    let d = var.len();
    let limit = d as f64 * (n as f64).ln();
    let whiten = |dispersion: f64| -> Vec<Vec<f64>> {
        points
            .iter()
            .map(|p| {
                p.iter()
                    .zip(var)
                    .map(|(x, v)| x / (v * dispersion).sqrt())
                    .collect()
            })
            .collect()
    };
    // Visits that scatter well beyond the floor show as a gap in the merge heights: many
    // small merges (one goal's visits), then a jump of more than an order of magnitude to
    // the merges between goals. Where there is one, the groups are those below it.
    let merges = ward(&whiten(1.0));
    let heights: Vec<f64> = merges.iter().map(|m| m.2).collect();
    let gap = (0..heights.len().saturating_sub(1))
        .filter(|&m| heights[m] >= limit)
        .map(|m| (m, heights[m + 1] / heights[m].max(1e-300)))
        .max_by(|x, y| x.1.total_cmp(&y.1));
    if let Some((m, ratio)) = gap {
        // Many merges beyond the floor below the gap: scatter, not one close pair of goals.
        let scattered = heights[..=m].iter().filter(|&&h| h >= limit).count();
        if ratio > GAP_RATIO && scattered >= 2.max(n / 4) {
            return labels_at(n, &merges, n - (m + 1));
        }
    }
    // Otherwise K by BIC, the floor raised by whatever scatter the groups found show
    // (never lowered: an over-split grouping would understate it).
    let mut dispersion = 1.0;
    let mut labels = vec![0; n];
    for _ in 0..5 {
        let merges = ward(&whiten(dispersion));
        // Ward's merge heights are the increase in the (whitened) residual sum: a merge
        // pays for itself while it costs less than the d parameters it saves.
        let k = n - merges.iter().take_while(|m| m.2 < limit).count();
        labels = labels_at(n, &merges, k);
        let (mut ss, mut dof) = (0.0, 0.0);
        for g in 0..k {
            let members: Vec<usize> = (0..n).filter(|&i| labels[i] == g).collect();
            if members.len() < 2 {
                continue;
            }
            for j in 0..d {
                let mean =
                    members.iter().map(|&i| points[i][j]).sum::<f64>() / members.len() as f64;
                ss += members
                    .iter()
                    .map(|&i| (points[i][j] - mean).powi(2) / var[j])
                    .sum::<f64>();
            }
            dof += (d * (members.len() - 1)) as f64;
        }
        let next = if dof > 0.0 {
            (ss / dof).max(dispersion)
        } else {
            dispersion
        };
        if next <= 1.05 * dispersion {
            break;
        }
        dispersion = next;
    }
    labels
}

/// Group goal points of which some are precise (where the arm rested) and some are not
/// (where it stopped, or a proportional fit's): the precise ones are grouped by
/// [`group_goals`]; each other one joins the group it is clearly nearest (at most half as
/// far as the next), and those that join none are grouped among themselves.
pub fn group_with_anchors(points: &[Vec<f64>], precise: &[bool], var: &[f64]) -> Vec<usize> {
    let anchors: Vec<usize> = (0..points.len()).filter(|&i| precise[i]).collect();
    if anchors.is_empty() || anchors.len() == points.len() {
        return group_goals(points, var);
    }
    let anchor_pts: Vec<Vec<f64>> = anchors.iter().map(|&i| points[i].clone()).collect();
    let anchor_labels = group_goals(&anchor_pts, var);
    let k = anchor_labels.iter().max().map_or(0, |m| m + 1);
    let means: Vec<Vec<f64>> = (0..k)
        .map(|c| {
            let m: Vec<&Vec<f64>> = anchor_pts
                .iter()
                .zip(&anchor_labels)
                .filter(|(_, l)| **l == c)
                .map(|(p, _)| p)
                .collect();
            (0..var.len())
                .map(|j| m.iter().map(|p| p[j]).sum::<f64>() / m.len() as f64)
                .collect()
        })
        .collect();
    let dist = |p: &[f64], q: &[f64]| {
        p.iter()
            .zip(q)
            .zip(var)
            .map(|((a, b), v)| (a - b).powi(2) / v)
            .sum::<f64>()
    };
    let mut labels = vec![usize::MAX; points.len()];
    for (&i, &l) in anchors.iter().zip(&anchor_labels) {
        labels[i] = l;
    }
    let mut leftover = Vec::new();
    for i in (0..points.len()).filter(|&i| !precise[i]) {
        let mut d: Vec<(usize, f64)> = means
            .iter()
            .enumerate()
            .map(|(c, m)| (c, dist(&points[i], m)))
            .collect();
        d.sort_by(|x, y| x.1.total_cmp(&y.1));
        // Distances are squared: "half as far" is a quarter. With one group there is no
        // other to be nearer than: the point joins it only where grouping would merge it
        // (within the cost of the parameters it saves, as in [`group_goals`]).
        let joins = match d.get(1) {
            Some(second) => d[0].1 <= 0.25 * second.1,
            None => 0.5 * d[0].1 < var.len() as f64 * (points.len() as f64).ln(),
        };
        if joins {
            labels[i] = d[0].0;
        } else {
            leftover.push(i);
        }
    }
    if !leftover.is_empty() {
        let pts: Vec<Vec<f64>> = leftover.iter().map(|&i| points[i].clone()).collect();
        for (&i, l) in leftover.iter().zip(group_goals(&pts, var)) {
            labels[i] = k + l;
        }
    }
    by_first_appearance(&labels).0
}

/// Ward's hierarchical clustering by the nearest-neighbour chain: the n − 1 merges as
/// (cluster a, cluster b, increase in the residual sum), in increasing order of height.
/// Clusters are numbered as in SciPy: points 0..n, then n + i for the i-th merge.
pub(super) fn ward(points: &[Vec<f64>]) -> Vec<(usize, usize, f64)> {
    let n = points.len();
    let dist = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
    // Ward distance between clusters: (|A||B| / (|A| + |B|)) |μA − μB|², kept by
    // Lance-Williams updates in a full matrix.
    let mut dm = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..i {
            let x = 0.5 * dist(&points[i], &points[j]);
            dm[i * n + j] = x;
            dm[j * n + i] = x;
        }
    }
    let mut size = vec![1usize; n];
    let mut alive = vec![true; n];
    let mut id: Vec<usize> = (0..n).collect();
    let mut merges = Vec::with_capacity(n.saturating_sub(1));
    let mut chain: Vec<usize> = Vec::new();
    let mut remaining = n;
    while remaining > 1 {
        if chain.is_empty() {
            chain.push((0..n).find(|&i| alive[i]).expect("a cluster"));
        }
        loop {
            let a = *chain.last().unwrap();
            let prev = if chain.len() >= 2 {
                Some(chain[chain.len() - 2])
            } else {
                None
            };
            // Nearest alive neighbour of a; ties go to the previous element, so the chain ends.
            let mut best: Option<(usize, f64)> = prev.map(|p| (p, dm[a * n + p]));
            for b in 0..n {
                if b != a && alive[b] && best.is_none_or(|(_, x)| dm[a * n + b] < x) {
                    best = Some((b, dm[a * n + b]));
                }
            }
            let (b, x) = best.expect("another cluster");
            if Some(b) == prev {
                chain.pop();
                chain.pop();
                merges.push((a.min(b), a.max(b), x));
                let (keep, gone) = (a.min(b), a.max(b));
                for k in 0..n {
                    if alive[k] && k != keep && k != gone {
                        let (sa, sb, sk) = (size[keep] as f64, size[gone] as f64, size[k] as f64);
                        let v = ((sa + sk) * dm[keep * n + k] + (sb + sk) * dm[gone * n + k]
                            - sk * x)
                            / (sa + sb + sk);
                        dm[keep * n + k] = v;
                        dm[k * n + keep] = v;
                    }
                }
                size[keep] += size[gone];
                alive[gone] = false;
                remaining -= 1;
                break;
            }
            chain.push(b);
        }
    }
    // Heights in order, with SciPy's cluster numbering (slots stand for their latest cluster).
    let mut order: Vec<usize> = (0..merges.len()).collect();
    order.sort_by(|&x, &y| merges[x].2.total_cmp(&merges[y].2).then(x.cmp(&y)));
    let mut out = Vec::with_capacity(merges.len());
    let mut owner: Vec<usize> = (0..n).collect();
    for (i, &m) in order.iter().enumerate() {
        let (a, b, x) = merges[m];
        out.push((id[find(&mut owner, a)], id[find(&mut owner, b)], x));
        let (ra, rb) = (find(&mut owner, a), find(&mut owner, b));
        owner[rb] = ra;
        id[ra] = n + i;
    }
    out
}

pub(super) fn find(owner: &mut [usize], mut x: usize) -> usize {
    while owner[x] != x {
        owner[x] = owner[owner[x]];
        x = owner[x];
    }
    x
}

/// Labels (by first appearance) after the first `n − k` merges.
pub(super) fn labels_at(n: usize, merges: &[(usize, usize, f64)], k: usize) -> Vec<usize> {
    let mut owner: Vec<usize> = (0..2 * n).collect();
    for (i, &(a, b, _)) in merges.iter().take(n - k).enumerate() {
        owner[a] = n + i;
        owner[b] = n + i;
    }
    let root = |mut x: usize| {
        while owner[x] != x {
            x = owner[x];
        }
        x
    };
    let mut seen: Vec<usize> = Vec::new();
    (0..n)
        .map(|i| {
            let r = root(i);
            match seen.iter().position(|&s| s == r) {
                Some(p) => p,
                None => {
                    seen.push(r);
                    seen.len() - 1
                }
            }
        })
        .collect()
}

/// A jump between consecutive merge heights this large separates one goal's visits from
/// distinct goals.
pub const GAP_RATIO: f64 = 25.0;

/// Labels renumbered by first appearance, and the old label of each new one.
pub fn by_first_appearance(labels: &[usize]) -> (Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = Vec::new();
    for &l in labels {
        if !order.contains(&l) {
            order.push(l);
        }
    }
    let renumbered = labels
        .iter()
        .map(|l| order.iter().position(|o| o == l).unwrap())
        .collect();
    (renumbered, order)
}
