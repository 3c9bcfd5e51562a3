//! Standard normal draws for the filter's hot loop: the Marsaglia–Tsang ziggurat
//! (256 layers) fed 32 bits at a time, two draws per 64-bit output of the RNG. Layer,
//! sign and magnitude come from disjoint bits (Doornik's correction). About 99% of draws
//! take the fast path: one table look-up, one multiply, one compare.

use rand::{Rng, RngCore};
use std::sync::OnceLock;

const LAYERS: usize = 256;
const R: f64 = 3.6541528853610088; // start of the tail
const V: f64 = 0.00492867323399; // area of each layer
const M: f64 = (1u32 << 23) as f64; // magnitude bits: 32 less 8 for the layer, 1 for the sign

struct Tables {
    k: [u32; LAYERS],
    w: [f64; LAYERS],
    f: [f64; LAYERS],
}

fn tables() -> &'static Tables {
    static T: OnceLock<Tables> = OnceLock::new();
    T.get_or_init(|| {
        let mut t = Tables { k: [0; LAYERS], w: [0.0; LAYERS], f: [0.0; LAYERS] };
        let mut dn = R;
        let mut tn = dn;
        let q = V / (-0.5 * dn * dn).exp();
        t.k[0] = ((dn / q) * M) as u32;
        t.k[1] = 0;
        t.w[0] = q / M;
        t.w[LAYERS - 1] = dn / M;
        t.f[0] = 1.0;
        t.f[LAYERS - 1] = (-0.5 * dn * dn).exp();
        for i in (1..LAYERS - 1).rev() {
            dn = (-2.0 * (V / dn + (-0.5 * dn * dn).exp()).ln()).sqrt();
            t.k[i + 1] = ((dn / tn) * M) as u32;
            tn = dn;
            t.f[i] = (-0.5 * dn * dn).exp();
            t.w[i] = dn / M;
        }
        t
    })
}

#[inline(always)]
fn from_bits<G: RngCore>(t: &Tables, bits: u32, rng: &mut G) -> f64 {
    let i = (bits & 255) as usize;
    let j = bits >> 9;
    let x = j as f64 * t.w[i];
    let x = if j < t.k[i] { x } else { slow(t, i, x, rng) };
    // Branch-free sign: a random sign bit would defeat the branch predictor.
    f64::from_bits(x.to_bits() ^ (((bits & 256) as u64) << 55))
}

#[cold]
fn slow<G: RngCore>(t: &Tables, mut i: usize, mut x: f64, rng: &mut G) -> f64 {
    loop {
        if i == 0 {
            // The tail beyond R, by Marsaglia's method.
            loop {
                let a = -(1.0 - rng.gen::<f64>()).ln() / R;
                let b = -(1.0 - rng.gen::<f64>()).ln();
                if b + b >= a * a {
                    return R + a;
                }
            }
        }
        if t.f[i] + rng.gen::<f64>() * (t.f[i - 1] - t.f[i]) < (-0.5 * x * x).exp() {
            return x;
        }
        let bits = rng.next_u32();
        i = (bits & 255) as usize;
        let j = bits >> 9;
        x = j as f64 * t.w[i];
        if j < t.k[i] {
            return x;
        }
    }
}

/// Fill `out` with independent standard normal draws.
#[inline]
pub fn fill_standard_normal<G: RngCore>(rng: &mut G, out: &mut [f64]) {
    let t = tables();
    let mut chunks = out.chunks_exact_mut(2);
    for pair in &mut chunks {
        let u = rng.next_u64();
        pair[0] = from_bits(t, u as u32, rng);
        pair[1] = from_bits(t, (u >> 32) as u32, rng);
    }
    if let [last] = chunks.into_remainder() {
        *last = from_bits(t, rng.next_u64() as u32, rng);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn phi(x: f64) -> f64 {
        // Abramowitz–Stegun 7.1.26 erf, |error| < 1.5e-7.
        let z = x.abs() / std::f64::consts::SQRT_2;
        let t = 1.0 / (1.0 + 0.3275911 * z);
        let y = 1.0 - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t + 0.254829592) * t * (-z * z).exp();
        0.5 * (1.0 + if x >= 0.0 { y } else { -y })
    }

    #[test]
    fn draws_are_standard_normal() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let n = 1_000_001;
        let mut v = vec![0.0; n];
        fill_standard_normal(&mut rng, &mut v);
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let kurt = v.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n as f64 / (var * var);
        assert!(mean.abs() < 0.005, "{mean}");
        assert!((var - 1.0).abs() < 0.005, "{var}");
        assert!((kurt - 3.0).abs() < 0.03, "{kurt}");
        // Kolmogorov–Smirnov distance to the normal CDF; the 1% critical value is 1.63/sqrt(n).
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let d = v
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let c = phi(x);
                (c - i as f64 / n as f64).abs().max(((i + 1) as f64 / n as f64 - c).abs())
            })
            .fold(0.0, f64::max);
        assert!(d < 1.63 / (n as f64).sqrt(), "KS distance {d}");
        // The tail is reached, and symmetric.
        assert!(v[0] < -4.0 && v[n - 1] > 4.0);
        let beyond = v.iter().filter(|x| x.abs() > R).count() as f64 / n as f64;
        assert!((beyond - 2.0 * (1.0 - phi(R))).abs() < 2e-4, "{beyond}");
    }
}
