//! Order statistics the motion readings share: a quantile, and the peaks of a speed
//! profile either side of a stretch.

/// The highest value of `shares[lo..hi]` up to and from each sample.
pub(crate) fn peaks_beside(shares: &[f64], lo: usize, hi: usize) -> (Vec<f64>, Vec<f64>) {
    let mut left = vec![0.0f64; hi - lo];
    let mut right = vec![0.0f64; hi - lo];
    let mut m = 0.0f64;
    for t in lo..hi {
        m = m.max(shares[t]);
        left[t - lo] = m;
    }
    m = 0.0;
    for t in (lo..hi).rev() {
        m = m.max(shares[t]);
        right[t - lo] = m;
    }
    (left, right)
}

pub(crate) fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}
