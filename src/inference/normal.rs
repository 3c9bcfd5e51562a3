//! Standard normal draws for the filter's hot loop: the Marsaglia–Tsang ziggurat
//! (256 layers) fed 32 bits at a time, two draws per 64-bit output of the RNG. Layer,
//! sign and magnitude come from disjoint bits (Doornik's correction). About 99% of draws
//! take the fast path: one table look-up, one multiply, one compare, which vectorises.

use rand::{Rng, RngCore};
use std::sync::OnceLock;

const LAYERS: usize = 256;
#[allow(clippy::excessive_precision)] // Marsaglia and Tsang's constant as published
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
        let mut t = Tables {
            k: [0; LAYERS],
            w: [0.0; LAYERS],
            f: [0.0; LAYERS],
        };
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

/// A batch generator of standard normal draws: four interleaved xoshiro256++ streams
/// give 8 x 32 bits per round, and the ziggurat's fast path takes all 8 at once (AVX2
/// where the CPU has it); the rare draws that miss it are finished one by one from a
/// SplitMix64 stream, in lane order. The portable and AVX2 code give the same numbers.
pub struct NoiseStream {
    s: [[u64; 4]; 4], // s[word][lane]
    fallback: rand_xoshiro::SplitMix64,
    simd: bool,
}

#[inline(always)]
fn with_sign(x: f64, bits: u32) -> f64 {
    f64::from_bits(x.to_bits() ^ (((bits & 256) as u64) << 55))
}

impl NoiseStream {
    pub fn new(seed: u64) -> Self {
        use rand::SeedableRng;
        let mut sm = rand_xoshiro::SplitMix64::seed_from_u64(seed);
        let mut s = [[0u64; 4]; 4];
        for word in s.iter_mut() {
            for lane in word.iter_mut() {
                *lane = sm.next_u64();
            }
        }
        NoiseStream {
            s,
            fallback: sm,
            simd: true,
        }
    }

    /// Use the portable code even where AVX2 is available (to check they agree).
    pub fn portable(mut self) -> Self {
        self.simd = false;
        self
    }

    /// Fill `out` with independent standard normal draws.
    pub fn fill(&mut self, out: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if self.simd && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present, checked just above.
            return unsafe { self.fill_avx2(out) };
        }
        self.fill_portable(out)
    }

    fn fill_portable(&mut self, out: &mut [f64]) {
        let t = tables();
        let mut batch = [0.0f64; 8];
        for chunk in out.chunks_mut(8) {
            let [s0, s1, s2, s3] = &mut self.s;
            let mut bits = [0u32; 8];
            for l in 0..4 {
                let r = s0[l]
                    .wrapping_add(s3[l])
                    .rotate_left(23)
                    .wrapping_add(s0[l]);
                bits[2 * l] = r as u32;
                bits[2 * l + 1] = (r >> 32) as u32;
                let tt = s1[l] << 17;
                s2[l] ^= s0[l];
                s3[l] ^= s1[l];
                s1[l] ^= s2[l];
                s0[l] ^= s3[l];
                s2[l] ^= tt;
                s3[l] = s3[l].rotate_left(45);
            }
            for (l, &b) in bits.iter().enumerate() {
                let i = (b & 255) as usize;
                let j = b >> 9;
                let x = j as f64 * t.w[i];
                let x = if j < t.k[i] {
                    x
                } else {
                    slow(t, i, x, &mut self.fallback)
                };
                batch[l] = with_sign(x, b);
            }
            // A fixed-size copy for whole batches: a variable one is a memcpy call.
            match <&mut [f64; 8]>::try_from(&mut *chunk) {
                Ok(whole) => *whole = batch,
                Err(_) => chunk.copy_from_slice(&batch[..chunk.len()]),
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn fill_avx2(&mut self, out: &mut [f64]) {
        use std::arch::x86_64::*;
        let t = tables();
        let load = |w: &[u64; 4]| _mm256_loadu_si256(w.as_ptr() as *const __m256i);
        let (mut s0, mut s1, mut s2, mut s3) = (
            load(&self.s[0]),
            load(&self.s[1]),
            load(&self.s[2]),
            load(&self.s[3]),
        );
        let mask_sign = _mm256_set1_epi32(256);
        let mut batch = [0.0f64; 8];
        let mut bits = [0u32; 8];
        for chunk in out.chunks_mut(8) {
            let sum = _mm256_add_epi64(s0, s3);
            let r = _mm256_add_epi64(
                _mm256_or_si256(_mm256_slli_epi64::<23>(sum), _mm256_srli_epi64::<41>(sum)),
                s0,
            );
            let tt = _mm256_slli_epi64::<17>(s1);
            s2 = _mm256_xor_si256(s2, s0);
            s3 = _mm256_xor_si256(s3, s1);
            s1 = _mm256_xor_si256(s1, s2);
            s0 = _mm256_xor_si256(s0, s3);
            s2 = _mm256_xor_si256(s2, tt);
            s3 = _mm256_or_si256(_mm256_slli_epi64::<45>(s3), _mm256_srli_epi64::<19>(s3));

            // Table look-ups one lane at a time: AVX2 gathers are many times slower
            // on CPUs with the Gather Data Sampling fix (Skylake to Ice Lake), and the
            // lanes' loads overlap anyway.
            _mm256_storeu_si256(bits.as_mut_ptr() as *mut __m256i, r);
            let (mut kk, mut ww) = ([0u32; 8], [0f64; 8]);
            for l in 0..8 {
                let i = (bits[l] & 255) as usize;
                kk[l] = t.k[i];
                ww[l] = t.w[i];
            }
            let j = _mm256_srli_epi32::<9>(r);
            let k = _mm256_loadu_si256(kk.as_ptr() as *const __m256i);
            // k and j are below 2^31, so the signed compare is the unsigned one.
            let hit = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(k, j))) as u32;
            let sign = _mm256_and_si256(r, mask_sign);
            let half = |v: __m256i, hi: bool| {
                if hi {
                    _mm256_extracti128_si256::<1>(v)
                } else {
                    _mm256_castsi256_si128(v)
                }
            };
            for (hi, at) in [(false, 0usize), (true, 4)] {
                let w = _mm256_loadu_pd(ww.as_ptr().add(at));
                let x = _mm256_mul_pd(_mm256_cvtepi32_pd(half(j, hi)), w);
                let s = _mm256_slli_epi64::<55>(_mm256_cvtepu32_epi64(half(sign, hi)));
                let x = _mm256_castsi256_pd(_mm256_xor_si256(_mm256_castpd_si256(x), s));
                _mm256_storeu_pd(batch.as_mut_ptr().add(at), x);
            }
            let mut miss = !hit & 0xff;
            if miss != 0 {
                while miss != 0 {
                    let l = miss.trailing_zeros() as usize;
                    miss &= miss - 1;
                    let b = bits[l];
                    let i = (b & 255) as usize;
                    let x = slow(t, i, (b >> 9) as f64 * t.w[i], &mut self.fallback);
                    batch[l] = with_sign(x, b);
                }
            }
            // A fixed-size copy for whole batches: a variable one is a memcpy call.
            match <&mut [f64; 8]>::try_from(&mut *chunk) {
                Ok(whole) => *whole = batch,
                Err(_) => chunk.copy_from_slice(&batch[..chunk.len()]),
            }
        }
        let store =
            |w: &mut [u64; 4], v: __m256i| _mm256_storeu_si256(w.as_mut_ptr() as *mut __m256i, v);
        store(&mut self.s[0], s0);
        store(&mut self.s[1], s1);
        store(&mut self.s[2], s2);
        store(&mut self.s[3], s3);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phi(x: f64) -> f64 {
        // Abramowitz–Stegun 7.1.26 erf, |error| < 1.5e-7.
        let z = x.abs() / std::f64::consts::SQRT_2;
        let t = 1.0 / (1.0 + 0.3275911 * z);
        let y = 1.0
            - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t
                + 0.254829592)
                * t
                * (-z * z).exp();
        0.5 * (1.0 + if x >= 0.0 { y } else { -y })
    }

    #[test]
    fn batched_draws_are_standard_normal_and_the_same_on_every_cpu() {
        let mut v = vec![0.0; 1_000_003];
        NoiseStream::new(9).fill(&mut v);
        let mut p = vec![0.0; v.len()];
        NoiseStream::new(9).portable().fill(&mut p);
        assert!(v == p, "AVX2 and portable draws differ");
        // Filling in pieces that are multiples of the batch gives the same numbers.
        let mut w = vec![0.0; 64];
        let mut s = NoiseStream::new(9);
        s.fill(&mut w[..40]);
        s.fill(&mut w[40..]);
        assert_eq!(&v[..64], &w[..]);
        let lag1 = (0..v.len() - 1).map(|i| v[i] * v[i + 1]).sum::<f64>() / v.len() as f64;
        assert!(lag1.abs() < 0.005, "lag-1 correlation {lag1}");
        check_normal(v);
    }

    fn check_normal(mut v: Vec<f64>) {
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let kurt = v.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n as f64 / (var * var);
        assert!(mean.abs() < 0.005, "{mean}");
        assert!((var - 1.0).abs() < 0.005, "{var}");
        assert!((kurt - 3.0).abs() < 0.03, "{kurt}");
        // Kolmogorov–Smirnov distance to the normal CDF; the 1% critical value is 1.63/sqrt(n).
        v.sort_by(|a, b| a.total_cmp(b));
        let d = v
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let c = phi(x);
                (c - i as f64 / n as f64)
                    .abs()
                    .max(((i + 1) as f64 / n as f64 - c).abs())
            })
            .fold(0.0, f64::max);
        assert!(d < 1.63 / (n as f64).sqrt(), "KS distance {d}");
        // The tail is reached, and symmetric.
        assert!(v[0] < -4.0 && v[n - 1] > 4.0);
        let beyond = v.iter().filter(|x| x.abs() > R).count() as f64 / n as f64;
        assert!((beyond - 2.0 * (1.0 - phi(R))).abs() < 2e-4, "{beyond}");
    }
}
