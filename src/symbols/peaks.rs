/// Centred moving average with a window of `w` samples (shrinking at the ends).
pub fn smooth(x: &[f64], w: usize) -> Vec<f64> {
    let n = x.len();
    let half = w / 2;
    let mut prefix = vec![0.0; n + 1];
    for i in 0..n {
        prefix[i + 1] = prefix[i] + x[i];
    }
    (0..n)
        .map(|i| {
            let a = i.saturating_sub(half);
            let b = (i + half + 1).min(n);
            (prefix[b] - prefix[a]) / (b - a) as f64
        })
        .collect()
}

/// Local maxima of `x` whose topographic prominence is at least `min_prominence`, then
/// thinned so that no two are closer than `min_separation` samples (higher peaks win).
/// Plateaus count once, at their first sample. Returned in time order.
pub fn find_peaks(x: &[f64], min_separation: usize, min_prominence: f64) -> Vec<usize> {
    let n = x.len();
    let mut candidates = Vec::new();
    let mut i = 1;
    while i + 1 < n {
        if x[i] > x[i - 1] {
            let mut j = i;
            while j + 1 < n && x[j + 1] == x[i] {
                j += 1;
            }
            if j + 1 < n && x[j + 1] < x[i] {
                candidates.push(i);
            }
            i = j + 1;
        } else {
            i += 1;
        }
    }
    // Prominence: height above the higher of the two lowest points reached before
    // meeting a higher sample on each side.
    let prominent: Vec<usize> = candidates
        .into_iter()
        .filter(|&p| {
            let h = x[p];
            let mut left_min = h;
            let mut k = p;
            while k > 0 {
                k -= 1;
                if x[k] > h {
                    break;
                }
                left_min = left_min.min(x[k]);
            }
            let mut right_min = h;
            let mut k = p;
            while k + 1 < n {
                k += 1;
                if x[k] > h {
                    break;
                }
                right_min = right_min.min(x[k]);
            }
            h - left_min.max(right_min) >= min_prominence
        })
        .collect();
    let mut by_height = prominent.clone();
    by_height.sort_by(|&a, &b| x[b].partial_cmp(&x[a]).unwrap().then(a.cmp(&b)));
    let mut kept: Vec<usize> = Vec::new();
    for p in by_height {
        if kept.iter().all(|&k| k.abs_diff(p) >= min_separation) {
            kept.push(p);
        }
    }
    kept.sort_unstable();
    kept
}
