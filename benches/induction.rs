use criterion::{black_box, criterion_group, criterion_main, Criterion};
use funnel::program::induce;
use rand::{Rng, SeedableRng};

fn traces() -> Vec<(&'static str, Vec<usize>)> {
    // The paper's pattern, repeated to 10,000 symbols.
    let unit = [2, 1, 4, 0, 3, 0, 4, 1, 2, 3];
    let paper: Vec<usize> = unit.iter().cycle().take(10_000).copied().collect();
    // Demonstration-like: the pattern with occasional wrong symbols.
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
    let noisy: Vec<usize> = paper
        .iter()
        .map(|&s| {
            if rng.gen_bool(0.02) {
                rng.gen_range(0..5)
            } else {
                s
            }
        })
        .collect();
    // No structure at all: five symbols, no immediate repeats.
    let mut random = vec![0usize];
    while random.len() < 10_000 {
        let s = rng.gen_range(0..5);
        if s != *random.last().unwrap() {
            random.push(s);
        }
    }
    vec![
        ("paper_pattern", paper),
        ("noisy_pattern", noisy),
        ("random", random),
    ]
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("induce_10k");
    g.sample_size(10);
    for (name, t) in traces() {
        g.bench_function(name, |b| b.iter(|| induce(black_box(&t))));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
