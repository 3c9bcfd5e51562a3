use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use funnel::robot::RobotModel;

fn fk(c: &mut Criterion) {
    let robot = RobotModel::bundled_pr2_arm();
    let poses: Vec<[f64; 8]> = (0..1000)
        .map(|i| {
            let x = i as f64 * 0.001;
            [
                0.1 * x,
                -x,
                0.5 * x,
                x,
                -1.2 * x,
                2.0 * x,
                -0.7 * x,
                3.0 * x,
            ]
        })
        .collect();
    let mut g = c.benchmark_group("fk");
    g.throughput(Throughput::Elements(poses.len() as u64));
    g.bench_function("pr2_arm_tool_pose_x1000", |b| {
        b.iter(|| {
            for q in &poses {
                black_box(robot.chain.forward(black_box(q)));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, fk);
criterion_main!(benches);
