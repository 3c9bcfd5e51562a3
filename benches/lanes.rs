//! Would f32 lanes speed the filter up? The arithmetic of one filter step (jitter, the
//! likelihood of the observed control, weights, the resampling gather) on N particles x
//! 8 joints, written once and run in f64 and in f32 over the same precomputed normals
//! (the RNG aside). The filter itself is f64; this measures what a move to f32 could buy
//! before doing it (issue 20). `cargo bench --bench lanes`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

trait F:
    Copy
    + Default
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + PartialOrd
{
    fn from(x: f64) -> Self;
    fn to(self) -> f64;
    fn exp(self) -> Self;
    fn abs(self) -> Self;
}
impl F for f64 {
    fn from(x: f64) -> Self {
        x
    }
    fn to(self) -> f64 {
        self
    }
    fn exp(self) -> Self {
        f64::exp(self)
    }
    fn abs(self) -> Self {
        f64::abs(self)
    }
}
impl F for f32 {
    fn from(x: f64) -> Self {
        x as f32
    }
    fn to(self) -> f64 {
        self as f64
    }
    fn exp(self) -> Self {
        f32::exp(self)
    }
    fn abs(self) -> Self {
        f32::abs(self)
    }
}

#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn step<T: F>(
    n: usize,
    d: usize,
    goals: &mut [T],
    next: &mut [T],
    gains: &mut [T],
    z: &[T],
    logw: &mut [T],
    w: &mut [T],
    anc: &[usize],
    theta: &[T],
    u: &[T],
    q: T,
    h: &[T],
) -> f64 {
    for j in 0..d {
        let g = &mut goals[j * n..(j + 1) * n];
        for (g, z) in g.iter_mut().zip(&z[j * n..(j + 1) * n]) {
            *g = *g + q * *z;
        }
    }
    for (g, z) in gains.iter_mut().zip(&z[d * n..]) {
        *g = (*g + q * *z).abs();
    }
    for l in logw.iter_mut() {
        *l = T::default();
    }
    for j in 0..d {
        let (uj, xj, hj) = (u[j], theta[j], h[j]);
        let g = &goals[j * n..(j + 1) * n];
        for ((ll, &gj), &k) in logw.iter_mut().zip(g).zip(&*gains) {
            let r = uj - k * (gj - xj);
            *ll = *ll - r * r * hj;
        }
    }
    let mut max = logw[0];
    for &l in logw.iter() {
        if l > max {
            max = l;
        }
    }
    let mut sum = 0.0f64;
    for (wi, &l) in w.iter_mut().zip(&*logw) {
        *wi = (l - max).exp();
        sum += wi.to();
    }
    for j in 0..d {
        let src = &goals[j * n..(j + 1) * n];
        let dst = &mut next[j * n..(j + 1) * n];
        for (o, &a) in dst.iter_mut().zip(anc) {
            *o = src[a];
        }
    }
    goals.swap_with_slice(next);
    sum
}

struct Cloud<T> {
    n: usize,
    d: usize,
    goals: Vec<T>,
    next: Vec<T>,
    gains: Vec<T>,
    z: Vec<T>,
    anc: Vec<usize>,
    logw: Vec<T>,
    w: Vec<T>,
    theta: Vec<T>,
    u: Vec<T>,
    h: Vec<T>,
}

fn cloud<T: F>(n: usize, d: usize) -> Cloud<T> {
    let mut s: u64 = 0x9e3779b97f4a7c15;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let goals: Vec<T> = (0..n * d).map(|_| T::from(rnd())).collect();
    let next = goals.clone();
    let gains: Vec<T> = (0..n).map(|_| T::from(1.0 + rnd())).collect();
    let z: Vec<T> = (0..(d + 1) * n).map(|_| T::from(rnd() - 0.5)).collect();
    let anc: Vec<usize> = (0..n).map(|_| (rnd() * n as f64) as usize).collect();
    let (logw, w) = (vec![T::default(); n], vec![T::default(); n]);
    let theta: Vec<T> = (0..d).map(|_| T::from(rnd())).collect();
    let u: Vec<T> = (0..d).map(|_| T::from(rnd() - 0.5)).collect();
    let h: Vec<T> = (0..d).map(|_| T::from(50.0)).collect();
    Cloud {
        n,
        d,
        goals,
        next,
        gains,
        z,
        anc,
        logw,
        w,
        theta,
        u,
        h,
    }
}

fn step_of<T: F>(c: &mut Cloud<T>) -> f64 {
    step(
        c.n,
        c.d,
        &mut c.goals,
        &mut c.next,
        &mut c.gains,
        &c.z,
        &mut c.logw,
        &mut c.w,
        &c.anc,
        &c.theta,
        &c.u,
        T::from(1e-3),
        &c.h,
    )
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("lanes");
    for n in [1_000usize, 10_000, 100_000] {
        g.throughput(Throughput::Elements(n as u64));
        let mut c64 = cloud::<f64>(n, 8);
        g.bench_with_input(BenchmarkId::new("f64", n), &n, |b, _| {
            b.iter(|| step_of(&mut c64))
        });
        let mut c32 = cloud::<f32>(n, 8);
        g.bench_with_input(BenchmarkId::new("f32", n), &n, |b, _| {
            b.iter(|| step_of(&mut c32))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
