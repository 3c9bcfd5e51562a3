//! The workbench's costs: rendering a frame at 200x60 with full-length plots, the bytes a
//! one-step change sends to the terminal, and a step forward or back (engine step or
//! exact seek, plus the snapshot the UI draws from) at positions across the fixture.

use criterion::{criterion_group, criterion_main, Criterion};
use funnel::inference::Config;
use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::stepper::{RunInputs, Stepper};
use funnel::pipeline::PriorSpec;
use funnel::tui::state::State;
use funnel::tui::theme::{ColorMode, Theme};
use ratatui::backend::{CrosstermBackend, TestBackend};
use ratatui::Terminal;
use std::io::Write;
use std::path::Path;
use std::sync::{Arc, Mutex};

fn demo() -> Arc<funnel::log::Demo> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
    Arc::new(load_demo(&path, &LoadOptions::default()).unwrap())
}

fn inputs() -> RunInputs {
    RunInputs::new(PriorSpec::Baseline, Config::default(), 0, 5).unwrap()
}

/// Counts what the backend writes.
#[derive(Clone, Default)]
struct Counter(Arc<Mutex<usize>>);
impl Write for Counter {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        *self.0.lock().unwrap() += b.len();
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn bench(c: &mut Criterion) {
    let demo = demo();
    let theme = Theme::new(ColorMode::Indexed256);
    let mut stepper = Stepper::new(demo.clone(), inputs()).unwrap();
    stepper.seek(demo.len());
    let state_at = |s: &mut Stepper, t: usize| {
        s.seek(t);
        let mut st = State::new("inspection.mcap".into(), inputs(), "sessions".into(), false);
        let snap = s.snapshot();
        let (mut overlays, _) =
            funnel::tui::view::Overlays::new(s.demo().clone(), &PriorSpec::Baseline, None);
        let overlay = overlays.of(&snap);
        st.a.snap = Some(funnel::tui::view::ShownRun::update(None, snap, overlay));
        st.a.busy = None;
        st
    };
    // Every plot full length: the end of the run, cursor in the middle.
    let full = state_at(&mut stepper, demo.len() / 2);
    let mut g = c.benchmark_group("tui");
    g.sample_size(30);
    let mut term = Terminal::new(TestBackend::new(200, 60)).unwrap();
    g.bench_function("render_frame_200x60", |b| {
        b.iter(|| {
            term.draw(|f| funnel::tui::panes::render(f, &full, &theme))
                .unwrap()
                .area
        })
    });
    // Bytes for one step: draw at t, then at t + 1, and count the second frame's output;
    // over 300 consecutive steps, a new camera frame every third.
    let counter = Counter::default();
    let mut term = Terminal::new(CrosstermBackend::new(counter.clone())).unwrap();
    term.resize(ratatui::layout::Rect::new(0, 0, 200, 60))
        .unwrap();
    let first = state_at(&mut stepper, 1999);
    term.draw(|f| funnel::tui::panes::render(f, &first, &theme))
        .unwrap();
    let mut per_step = Vec::new();
    for t in 2000..2300 {
        let st = state_at(&mut stepper, t);
        *counter.0.lock().unwrap() = 0;
        term.draw(|f| funnel::tui::panes::render(f, &st, &theme))
            .unwrap();
        per_step.push(*counter.0.lock().unwrap());
    }
    per_step.sort();
    println!(
        "bytes written per one-step redraw at 200x60 over 300 steps: median {}, mean {:.0}, max {}",
        per_step[150],
        per_step.iter().sum::<usize>() as f64 / 300.0,
        per_step[299]
    );
    // A step forward or back anywhere in the fixture, snapshot included (N = 1000): the
    // engine work behind one key press.
    let mut s = Stepper::new(demo.clone(), inputs()).unwrap();
    s.seek(demo.len());
    let positions: Vec<usize> = (1..40).map(|i| i * demo.len() / 40).collect();
    g.bench_function("step_back_1_and_snapshot", |bch| {
        bch.iter_custom(|iters| {
            let mut total = std::time::Duration::ZERO;
            for i in 0..iters as usize {
                let t = positions[i % positions.len()];
                s.seek(t);
                let t0 = std::time::Instant::now();
                s.seek(t - 1);
                std::hint::black_box(s.snapshot().t);
                total += t0.elapsed();
            }
            total
        })
    });
    g.bench_function("step_forward_1_and_snapshot", |bch| {
        bch.iter_custom(|iters| {
            let mut total = std::time::Duration::ZERO;
            for i in 0..iters as usize {
                let t = positions[i % positions.len()];
                s.seek(t);
                let t0 = std::time::Instant::now();
                s.step(1);
                std::hint::black_box(s.snapshot().t);
                total += t0.elapsed();
            }
            total
        })
    });
    g.finish();
    // Before the run has reached the end, a step back can cross a confirmed dip and
    // re-read the symbols on the samples before it: the worst case of a key press.
    let mut fresh = Stepper::new(demo.clone(), inputs()).unwrap();
    let mut times = Vec::new();
    for i in 1..=200usize {
        let t = i * (demo.len() - 2) / 200 + 1;
        fresh.seek(t);
        let t0 = std::time::Instant::now();
        fresh.seek(t - 1);
        std::hint::black_box(fresh.snapshot().t);
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(|a, b| a.total_cmp(b));
    println!(
        "step back 1 + snapshot before the end of the run (N = 1000, 200 positions): median {:.2} ms, 90th {:.2} ms, max {:.2} ms",
        times[100], times[180], times[199]
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
