//! Fetching one camera frame from a log on demand (decompress its chunk, decode the
//! image). Uses FUNNEL_BENCH_LOG when set (e.g. the 1 GB log of
//! `funnel simulate inspection --moves 67 --image-size 640x480 --fps 30 --image-noise 4`),
//! else writes a short 640x480 log. Prints the median and worst of fetching every frame
//! once in a shuffled order with a cache too small to help, then criterion's figure.
use criterion::{criterion_group, criterion_main, Criterion};
use funnel::log::{load_demo, LoadOptions};
use funnel::robot::RobotModel;
use funnel::sim::{self, InspectionOptions};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use std::time::Instant;

/// Frames 0..n in a shuffled order (the same every run), and the milliseconds `fetch`
/// took for each, sorted.
fn shuffled_ms(n: usize, mut fetch: impl FnMut(usize)) -> (Vec<usize>, Vec<f64>) {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1));
    let mut ms: Vec<f64> = order
        .iter()
        .map(|&i| {
            let t = Instant::now();
            fetch(i);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(|a, b| a.total_cmp(b));
    (order, ms)
}

fn frames(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = match std::env::var("FUNNEL_BENCH_LOG") {
        Ok(p) => std::path::PathBuf::from(p),
        Err(_) => {
            let p = dir.path().join("vga.mcap");
            let robot = RobotModel::bundled_pr2_arm();
            let opts = InspectionOptions {
                moves: 4,
                image_width: 640,
                image_height: 480,
                image_every: 3,
                image_noise: 4.0,
                ..Default::default()
            };
            let (scene, rec) = sim::simulate_inspection(&robot, &opts);
            sim::write_mcap(&p, &robot, funnel::robot::PR2_ARM_URDF, &scene, &rec, None).unwrap();
            p
        }
    };
    // A cache of one frame: every fetch in a shuffled order decodes from the log.
    let demo = load_demo(
        &path,
        &LoadOptions {
            frame_cache_bytes: Some(1),
            ..Default::default()
        },
    )
    .unwrap();
    let n = demo.images.len();
    let (order, ms) = shuffled_ms(n, |i| {
        assert!(!demo.images.frame(i).unwrap().rgb.is_empty())
    });
    eprintln!(
        "{}: {n} frames fetched once each in shuffled order: median {:.2} ms, p99 {:.2} ms, worst {:.2} ms",
        path.display(),
        ms[n / 2],
        ms[(n * 99 / 100).min(n - 1)],
        ms[n - 1]
    );
    let mut k = 0;
    c.bench_function("frame_fetch_shuffled", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            demo.images.frame(order[k]).unwrap().rgb.len()
        })
    });
}

/// Seeking a LeRobot camera video (640x480 AV1, SVT-AV1 at LeRobot's g=2 crf=30;
/// fixtures/video/av1-640x480.mp4): every frame once in a shuffled order, each decoded
/// from the keyframe before it; then stepping forward one frame at a time, as the
/// workbench does when playing.
fn video(c: &mut Criterion) {
    use funnel::log::video::VideoStream;
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/video/av1-640x480.mp4");
    let v = VideoStream::open(&path).unwrap();
    let n = v.len();
    let (order, ms) = shuffled_ms(n, |i| {
        assert_eq!(v.frame(i).unwrap().rgb.len(), 640 * 480 * 3)
    });
    eprintln!(
        "{}: {n} frames, {}: each once in shuffled order: median {:.2} ms, worst {:.2} ms",
        path.display(),
        v.describe(),
        ms[n / 2],
        ms[n - 1]
    );
    let mut g = c.benchmark_group("video_640x480_av1");
    let mut k = 0;
    g.bench_function("seek_shuffled", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            v.frame(order[k]).unwrap().rgb.len()
        })
    });
    let mut i = 0;
    g.bench_function("step_forward", |b| {
        b.iter(|| {
            i = (i + 1) % n;
            v.frame(i).unwrap().rgb.len()
        })
    });
    g.finish();
}

/// One frame's saliency map on one core, the paper's gradient times input against the
/// robust map (integrated gradients from a median-filtered image, the arm left out), on
/// the bundled demo's frames.
fn saliency(c: &mut Criterion) {
    use funnel::attribution::{Model, SaliencyParams};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    let model = Model::load(&funnel::attribution::bundled_model_path()).unwrap();
    let frames: Vec<_> = (0..demo.images.len())
        .step_by(97)
        .map(|i| demo.images.frame(i).unwrap())
        .collect();
    let mut g = c.benchmark_group("saliency_frame");
    g.sample_size(20);
    for (name, params) in [
        ("paper", SaliencyParams::paper()),
        ("robust", SaliencyParams::default()),
    ] {
        let mut k = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % frames.len();
                model
                    .frame_saliency(&demo, &frames[k], &params)
                    .unwrap()
                    .len()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, frames, video, saliency);
criterion_main!(benches);
