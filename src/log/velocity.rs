//! Velocities from positions, for logs whose messages carry none: a local quadratic fit
//! on the actual stamps (Savitzky-Golay on an uneven grid), over a window chosen from the
//! log's own rate, position noise and speeds. Central differences of noisy positions at
//! hundreds of hertz are mostly noise; a wider window trades that for a little smearing
//! at a switch, so the window is as narrow as the noise allows and never wider than
//! [`MAX_HALF_WINDOW_S`].

/// Widest half-window in seconds: wider would blur the switches between controllers.
pub const MAX_HALF_WINDOW_S: f64 = 0.05;
/// The velocity noise the window aims for, as a share of the joint's fast speeds...
pub const TARGET_NOISE_SHARE: f64 = 0.02;
/// ...once central differences leave more noise than this share.
pub const WIDEN_ABOVE_SHARE: f64 = 0.3;

/// How the velocities were estimated.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub velocities: Vec<f64>,
    /// Samples each side of a sample in its fit.
    pub half_window: usize,
    /// Per joint, the position noise read off the log (standard deviation).
    pub position_noise: Vec<f64>,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Per joint position noise: the median absolute third difference, which a smooth motion
/// hardly moves at these rates, scaled to a standard deviation (white noise gives third
/// differences of variance 20 σ²).
fn position_noise(positions: &[f64], n: usize, dof: usize) -> Vec<f64> {
    (0..dof)
        .map(|j| {
            let x = |t: usize| positions[t * dof + j];
            let d3: Vec<f64> = (3..n)
                .map(|t| (x(t) - 3.0 * x(t - 1) + 3.0 * x(t - 2) - x(t - 3)).abs())
                .collect();
            median(d3) / 0.6745 / 20f64.sqrt()
        })
        .collect()
}

/// The slope at `times[i]` of the least-squares quadratic through samples `a..=b` of joint
/// `j` (times relative to `times[i]`, for conditioning).
fn local_slope(
    times: &[f64],
    positions: &[f64],
    dof: usize,
    j: usize,
    i: usize,
    a: usize,
    b: usize,
) -> f64 {
    let (mut s0, mut s1, mut s2, mut s3, mut s4) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut y0, mut y1, mut y2) = (0.0, 0.0, 0.0);
    let x0 = positions[i * dof + j];
    for t in a..=b {
        let dt = times[t] - times[i];
        let y = positions[t * dof + j] - x0;
        let d2 = dt * dt;
        s0 += 1.0;
        s1 += dt;
        s2 += d2;
        s3 += d2 * dt;
        s4 += d2 * d2;
        y0 += y;
        y1 += y * dt;
        y2 += y * d2;
    }
    let m = nalgebra::Matrix3::new(s0, s1, s2, s1, s2, s3, s2, s3, s4);
    let r = nalgebra::Vector3::new(y0, y1, y2);
    match m.lu().solve(&r) {
        Some(c) if c[1].is_finite() => c[1],
        // Too few distinct stamps for a quadratic: a straight line through the ends.
        _ => {
            let dt = times[b] - times[a];
            if dt > 0.0 {
                (positions[b * dof + j] - positions[a * dof + j]) / dt
            } else {
                0.0
            }
        }
    }
}

/// Estimate velocities of `positions` (row-major `n x dof`) sampled at `times` (seconds).
pub fn estimate(times: &[f64], positions: &[f64], dof: usize) -> Estimate {
    estimate_with(
        times,
        positions,
        dof,
        TARGET_NOISE_SHARE,
        MAX_HALF_WINDOW_S,
        WIDEN_ABOVE_SHARE,
    )
}

/// [`estimate`] aiming for velocity noise of `target_share` of each joint's fast speeds,
/// with half-windows of at most `max_half_window_s`, widened only where central
/// differences leave more than `widen_above_share` (0: always).
pub fn estimate_with(
    times: &[f64],
    positions: &[f64],
    dof: usize,
    target_share: f64,
    max_half_window_s: f64,
    widen_above_share: f64,
) -> Estimate {
    let n = times.len();
    if n < 2 || dof == 0 {
        return Estimate {
            velocities: vec![0.0; n * dof],
            half_window: 1,
            position_noise: vec![0.0; dof],
        };
    }
    let mut dts: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if dts.is_empty() {
        dts.push(1.0);
    }
    let dt = median(dts);
    let noise = position_noise(positions, n, dof);
    let max_h = ((max_half_window_s / dt).floor() as usize).clamp(1, n.saturating_sub(1).max(1));
    // Fast speeds from differences over the widest window (little noise in them).
    let lag = max_h;
    let speed: Vec<f64> = (0..dof)
        .map(|j| {
            let v: Vec<f64> = (lag..n.saturating_sub(lag))
                .map(|t| {
                    let span = times[t + lag] - times[t - lag];
                    if span > 0.0 {
                        ((positions[(t + lag) * dof + j] - positions[(t - lag) * dof + j]) / span)
                            .abs()
                    } else {
                        0.0
                    }
                })
                .collect();
            quantile(v, 0.95)
        })
        .collect();
    // A quadratic's slope over 2h + 1 evenly spaced samples has the straight line's
    // variance, σ² / (dt² Σ k²) with Σ k² = h (h + 1) (2h + 1) / 3.
    let slope_sd = |sigma: f64, h: usize| {
        let hk = h as f64;
        sigma / (dt * (hk * (hk + 1.0) * (2.0 * hk + 1.0) / 3.0).sqrt())
    };
    // Central differences stand unless they are mostly noise for most moving joints (a
    // joint that hardly moves says little): a wider window blurs the switches the
    // controller model looks for, so it is only worth it when the noise would drown the
    // motion. The window is then the one most joints need.
    let moving: Vec<usize> = (0..dof)
        .filter(|&j| speed[j] > 10.0 * slope_sd(noise[j], max_h))
        .collect();
    let noise_share: Vec<f64> = moving
        .iter()
        .map(|&j| slope_sd(noise[j], 1) / speed[j])
        .collect();
    let mut half_window = 1;
    if !moving.is_empty() && median(noise_share) > widen_above_share {
        let needed: Vec<f64> = moving
            .iter()
            .map(|&j| {
                let target = target_share * speed[j];
                (1..=max_h)
                    .find(|&h| slope_sd(noise[j], h) <= target)
                    .unwrap_or(max_h) as f64
            })
            .collect();
        half_window = (median(needed) as usize).max(1);
    }
    let mut velocities = vec![0.0; n * dof];
    for i in 0..n {
        let (a, b) = (i.saturating_sub(half_window), (i + half_window).min(n - 1));
        for j in 0..dof {
            velocities[i * dof + j] = if half_window == 1 {
                // Central (one-sided at the ends) differences: the quadratic through three
                // samples, written out.
                let (a, b) = if i == 0 {
                    (0, 1)
                } else if i == n - 1 {
                    (n - 2, n - 1)
                } else {
                    (i - 1, i + 1)
                };
                let span = times[b] - times[a];
                if span > 0.0 {
                    (positions[b * dof + j] - positions[a * dof + j]) / span
                } else {
                    0.0
                }
            } else {
                local_slope(times, positions, dof, j, i, a, b)
            };
        }
    }
    Estimate {
        velocities,
        half_window,
        position_noise: noise,
    }
}

/// Per joint, how much the velocity between samples wobbles where the joint moves: the
/// median squared departure of each interval's velocity from the mean of its
/// neighbours', over the intervals faster than the joint's median (a wrong time base
/// makes the velocity wobble in proportion to the speed; position noise wobbles it
/// everywhere alike).
fn roughness(times: &[f64], positions: &[f64], dof: usize) -> Vec<f64> {
    let n = times.len();
    (0..dof)
        .map(|j| {
            let v: Vec<f64> = (1..n)
                .map(|i| {
                    (positions[i * dof + j] - positions[(i - 1) * dof + j])
                        / (times[i] - times[i - 1]).max(1e-12)
                })
                .collect();
            let typical = median(v.iter().map(|x| x.abs()).collect());
            median(
                (1..v.len().saturating_sub(1))
                    .filter(|&i| v[i].abs() > typical)
                    .map(|i| (v[i] - 0.5 * (v[i - 1] + v[i + 1])).powi(2))
                    .collect(),
            )
        })
        .collect()
}

/// The times the positions were sampled at, when they were sampled on a regular clock
/// but stamped with jitter (a recorder stamping each message as it arrives): stamps
/// rounded onto a regular grid of the median interval (drops leave whole ticks out),
/// fitted by a line, and taken when the positions move far more smoothly on that grid
/// than on the stamps (on the true sample times a motion is smooth; on the wrong ones
/// its velocity wobbles in proportion to its speed). Returns the grid times and the
/// stamps' jitter as a share of the interval.
pub fn regular_clock(times: &[f64], positions: &[f64], dof: usize) -> Option<(Vec<f64>, f64)> {
    let n = times.len();
    if n < 16 || dof == 0 {
        return None;
    }
    let dt = median(times.windows(2).map(|w| w[1] - w[0]).collect());
    if !(dt > 0.0) {
        return None;
    }
    // Ticks counted interval by interval (a long log's stamps drift from any one
    // interval's multiples): a dropped message leaves a whole tick out.
    let mut ticks = Vec::with_capacity(n);
    ticks.push(0.0);
    for w in times.windows(2) {
        let k = ((w[1] - w[0]) / dt).round().max(1.0);
        ticks.push(ticks.last().unwrap() + k);
    }
    // Least-squares line t = a + b k.
    let m = n as f64;
    let (mk, mt) = (ticks.iter().sum::<f64>() / m, times.iter().sum::<f64>() / m);
    let (mut skt, mut skk) = (0.0, 0.0);
    for (k, t) in ticks.iter().zip(times) {
        skt += (k - mk) * (t - mt);
        skk += (k - mk) * (k - mk);
    }
    let b = skt / skk;
    let a = mt - b * mk;
    let grid: Vec<f64> = ticks.iter().map(|k| a + b * k).collect();
    let jitter = (times
        .iter()
        .zip(&grid)
        .map(|(t, g)| (t - g).powi(2))
        .sum::<f64>()
        / m)
        .sqrt()
        / b;
    // Off the grid by a fifth of a tick or more: not a jittered regular clock.
    if !(jitter > 1e-3 && jitter < 0.2) {
        return None;
    }
    let on_stamps = roughness(times, positions, dof);
    let on_grid = roughness(&grid, positions, dof);
    let smoother = (0..dof)
        .filter(|&j| on_stamps[j] > 0.0 && on_grid[j] < 0.5 * on_stamps[j])
        .count();
    let moving = (0..dof).filter(|&j| on_stamps[j] > 0.0).count();
    (moving > 0 && smoother * 2 > moving).then_some((grid, jitter))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_on_a_quadratic_with_uneven_stamps() {
        let times: Vec<f64> = (0..200)
            .map(|i| i as f64 * 0.002 + if i % 3 == 0 { 0.0004 } else { 0.0 })
            .collect();
        let positions: Vec<f64> = times.iter().map(|t| 0.3 + 1.5 * t - 2.0 * t * t).collect();
        for i in [5, 50, 99, 150] {
            let v = local_slope(&times, &positions, 1, 0, i, i - 4, i + 4);
            assert!(
                (v - (1.5 - 4.0 * times[i])).abs() < 1e-6,
                "{v} at {}",
                times[i]
            );
        }
        // Without noise central differences stand, exact on even stamps.
        let even: Vec<f64> = (0..200).map(|i| i as f64 * 0.002).collect();
        let p: Vec<f64> = even.iter().map(|t| 0.3 + 1.5 * t - 2.0 * t * t).collect();
        let e = estimate(&even, &p, 1);
        assert_eq!(e.half_window, 1);
        assert!((e.velocities[100] - (1.5 - 4.0 * even[100])).abs() < 1e-9);
    }

    #[test]
    fn noisy_fast_logs_get_a_wider_window_and_less_noise() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let noise = Normal::new(0.0, 2e-3).unwrap();
        let times: Vec<f64> = (0..5000).map(|i| i as f64 / 500.0).collect();
        let truth = |t: f64| (t * 1.3).sin();
        let positions: Vec<f64> = times
            .iter()
            .map(|&t| truth(t) + noise.sample(&mut rng))
            .collect();
        let e = estimate(&times, &positions, 1);
        assert!(
            e.half_window > 5 && e.half_window <= 25,
            "{}",
            e.half_window
        );
        assert!(
            (e.position_noise[0] - 2e-3).abs() < 4e-4,
            "{:?}",
            e.position_noise
        );
        let err: f64 = (100..4900)
            .map(|i| (e.velocities[i] - 1.3 * (times[i] * 1.3).cos()).powi(2))
            .sum::<f64>()
            / 4800.0;
        // Central differences would leave about 1.4 rad/s of noise here.
        assert!(err.sqrt() < 0.05, "rms error {}", err.sqrt());
    }
}
