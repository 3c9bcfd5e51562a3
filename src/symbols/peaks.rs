//! Where one controller is clear. N_eff collapses at a controller switch (most particles
//! still follow the old controller) and recovers as the new one is identified, so the
//! series is read as dips at switches with one peak in each interval between them.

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

/// Switch dips: the lowest sample of each run of `x` below `level`; dips closer than
/// `min_separation` samples keep only the lower (the earlier on ties).
pub fn find_dips(x: &[f64], level: f64, min_separation: usize) -> Vec<usize> {
    let mut dips: Vec<usize> = Vec::new();
    let mut i = 0;
    while i < x.len() {
        if x[i] < level {
            let mut lowest = i;
            while i < x.len() && x[i] < level {
                if x[i] < x[lowest] {
                    lowest = i;
                }
                i += 1;
            }
            match dips.last_mut() {
                Some(last) if lowest - *last < min_separation => {
                    if x[lowest] < x[*last] {
                        *last = lowest;
                    }
                }
                _ => dips.push(lowest),
            }
        } else {
            i += 1;
        }
    }
    dips
}

/// The highest sample of `peak_of` in each interval between consecutive dips (and before
/// the first and after the last), keeping intervals at least `min_len` samples long
/// whose peak stands at least `min_prominence` above the higher of the dips that bound
/// it (dip values read on `dip_of`).
pub fn peaks_between(
    peak_of: &[f64],
    dip_of: &[f64],
    dips: &[usize],
    min_len: usize,
    min_prominence: f64,
) -> Vec<usize> {
    let n = peak_of.len();
    // Interval i runs from just after dip i-1 up to and including dip i.
    let mut bounds = vec![0];
    bounds.extend(dips.iter().map(|d| d + 1));
    bounds.push(n);
    bounds
        .windows(2)
        .filter(|w| w[1] > w[0] && w[1] - w[0] >= min_len)
        .filter_map(|w| {
            let top = (w[0]..w[1]).fold(
                w[0],
                |best, i| if peak_of[i] > peak_of[best] { i } else { best },
            );
            let left = (w[0] > 0).then(|| dip_of[w[0] - 1]);
            let right = (w[1] < n || dips.last() == Some(&(n - 1))).then(|| dip_of[w[1] - 1]);
            let base = match (left, right) {
                (Some(a), Some(b)) => a.max(b),
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => f64::NEG_INFINITY,
            };
            (peak_of[top] - base >= min_prominence).then_some(top)
        })
        .collect()
}
