//! The filter's inner loops over a block of particles: weights from log likelihoods
//! (a table-driven exp), the next generation's rows gathered by ancestor, and sums and
//! dot products in four lanes; AVX2 where the CPU has it, the same numbers either way.

/// A slice that blocks of one step write in disjoint parts from several threads.
#[derive(Clone, Copy)]
pub(super) struct SharedSlice<'a> {
    ptr: *mut f64,
    len: usize,
    _borrow: std::marker::PhantomData<&'a mut [f64]>,
}

impl<'a> SharedSlice<'a> {
    pub(super) fn new(s: &'a mut [f64]) -> Self {
        SharedSlice {
            ptr: s.as_mut_ptr(),
            len: s.len(),
            _borrow: std::marker::PhantomData,
        }
    }
    /// # Safety
    /// No two live parts may overlap.
    #[allow(clippy::mut_from_ref)]
    pub(super) unsafe fn part(&self, range: std::ops::Range<usize>) -> &mut [f64] {
        assert!(range.start <= range.end && range.end <= self.len);
        std::slice::from_raw_parts_mut(self.ptr.add(range.start), range.end - range.start)
    }
}

/// Turn one block's log likelihoods into weights e^(ll - max); returns their sum and sum
/// of squares. AVX2 where the CPU has it (the same numbers either way).
pub(super) fn weigh_block(w: &mut [f64], max: f64, simd: bool) -> (f64, f64) {
    #[inline(always)]
    fn weigh(w: &mut [f64], max: f64) -> (f64, f64) {
        let table = exp2_table();
        for x in w.iter_mut() {
            *x = exp_nonpositive(*x - max, table);
        }
        (sum4(w), dot(w, w))
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn weigh_avx2(w: &mut [f64], max: f64) -> (f64, f64) {
        weigh(w, max)
    }
    #[cfg(target_arch = "x86_64")]
    if simd && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is present, checked just above.
        return unsafe { weigh_avx2(w, max) };
    }
    let _ = simd;
    weigh(w, max)
}

/// One joint's row of the next generation (`dst[k] = src[ancestor k]`), returning the
/// row's weighted sum under `w`. AVX2 where the CPU has it.
pub(super) fn gather_row(
    src: &[f64],
    dst: &mut [f64],
    ancestors: &[usize],
    w: &[f64],
    simd: bool,
) -> f64 {
    #[inline(always)]
    fn gather(src: &[f64], dst: &mut [f64], ancestors: &[usize], w: &[f64]) -> f64 {
        // Ancestors are particle indices; checked once here instead of at every load.
        assert!(ancestors.iter().all(|&a| a < src.len()));
        for (dst, &a) in dst.iter_mut().zip(ancestors) {
            // SAFETY: every ancestor is below src.len(), asserted above.
            *dst = unsafe { *src.get_unchecked(a) };
        }
        dot(src, w)
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn gather_avx2(src: &[f64], dst: &mut [f64], ancestors: &[usize], w: &[f64]) -> f64 {
        gather(src, dst, ancestors, w)
    }
    #[cfg(target_arch = "x86_64")]
    if simd && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is present, checked just above.
        return unsafe { gather_avx2(src, dst, ancestors, w) };
    }
    let _ = simd;
    gather(src, dst, ancestors, w)
}

/// Sum with four independent partial sums, in the order of [`dot`]: the same as a dot
/// product with ones (x * 1 is exact), without the ones.
#[inline(always)]
pub(super) fn sum4(a: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let c = a.chunks_exact(4);
    let r = c.remainder();
    for x in c {
        for i in 0..4 {
            acc[i] += x[i];
        }
    }
    let tail: f64 = r.iter().sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Dot product with four independent partial sums: a single running sum is one long
/// chain of dependent additions, four let the CPU overlap them. The order is fixed, so
/// results stay bit-identical run to run.
#[inline(always)]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

pub(super) const EXP_TABLE_BITS: u32 = 8;

/// 2^(i/256) for i in 0..256.
pub(super) fn exp2_table() -> &'static [f64; 1 << EXP_TABLE_BITS] {
    static T: std::sync::OnceLock<[f64; 1 << EXP_TABLE_BITS]> = std::sync::OnceLock::new();
    T.get_or_init(|| std::array::from_fn(|i| (i as f64 / (1 << EXP_TABLE_BITS) as f64).exp2()))
}

/// e^x for x <= 0, inlined so the weight loop has no libm call: x = (256 k + i) ln2/256 +
/// r with |r| <= ln2/512, e^x = 2^k 2^(i/256) e^r, and e^r from five Taylor terms
/// (error below 1e-17 at |r| = 0.00136). Within 2 ulps of `f64::exp`. Below -708 the
/// value is under f64's normal range and, next to the largest weight (1), adds nothing
/// to any sum: 0.
// The ln 2 split is fdlibm's, digit for digit.
#[allow(clippy::excessive_precision)]
#[inline(always)]
pub(super) fn exp_nonpositive(x_in: f64, table: &[f64; 1 << EXP_TABLE_BITS]) -> f64 {
    // Branch-free, so the weight loop vectorises: out-of-range inputs (and NaN) are
    // computed at -708 and then zeroed by the mask.
    let in_range = x_in >= -708.0;
    let x = if in_range { x_in } else { -708.0 };
    const N: f64 = (1 << EXP_TABLE_BITS) as f64;
    const LN2_HI: f64 = 6.93147180369123816490e-01 / N;
    const LN2_LO: f64 = 1.90821492927058770002e-10 / N;
    // Round to nearest by the 1.5 * 2^52 trick: `f64::round` is a libm call on x86-64
    // without SSE4.1.
    const SHIFT: f64 = 6755399441055744.0;
    let shifted = x * (std::f64::consts::LOG2_E * N) + SHIFT;
    let m = shifted - SHIFT;
    // The integer sits in the low mantissa bits of `shifted`: no float-to-int
    // conversion, which AVX2 lacks for 64-bit integers.
    let mi = shifted.to_bits() as i64 - SHIFT.to_bits() as i64;
    let r = (x - m * LN2_HI) - m * LN2_LO;
    let (k, i) = (
        mi >> EXP_TABLE_BITS,
        (mi & ((1 << EXP_TABLE_BITS) - 1)) as usize,
    );
    let p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0)))));
    // k >= -1022 here, so 2^k is a normal number.
    let e = p * table[i] * f64::from_bits(((k + 1023) as u64) << 52);
    f64::from_bits(e.to_bits() & (in_range as u64).wrapping_neg())
}
