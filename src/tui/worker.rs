//! The engine off the UI thread: one worker per run on screen owns a stepper, takes
//! commands, and sends back snapshots. Steps queued while it is busy are merged, so the
//! UI never waits and never floods it.

use super::view::{Overlay, Overlays};
use crate::pipeline::record::RunRecord;
use crate::pipeline::stepper::{Snapshot, Stepper};
use crate::pipeline::{Job, PriorSpec};
use crate::session::export::{self, Format, What};
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender, TryRecvError};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub enum Command {
    Forward(usize),
    Back(usize),
    Seek(usize),
    /// While following a recording: back to the newest step, and stay with it.
    Live,
    /// Show the recording's camera `i` (0: the one modelled).
    Camera(usize),
    Save,
    Export {
        what: What,
        format: Format,
        path: PathBuf,
    },
}

/// What comes back to the UI thread: from the terminal or from a worker.
pub enum Msg {
    Key(ratatui::crossterm::event::KeyEvent),
    Mouse(ratatui::crossterm::event::MouseEvent),
    Resize,
    /// (side, generation, snapshot and its camera overlay)
    Snapshot(usize, u64, Box<(Snapshot, Overlay)>),
    Busy(usize, u64, String),
    Failed(usize, u64, String),
    Info(String),
    /// A run was saved (the message says where).
    Saved(String),
    Compare(Vec<super::state::CompareRow>, Vec<String>),
    /// The baseline's segmentation for the strip: (name, segments) or an error.
    Baseline(Result<(String, Vec<(usize, usize)>), String>),
    /// A dataset's episodes read together, or why not.
    Dataset(Result<Box<crate::pipeline::dataset::DatasetSummary>, String>),
    /// Each arm explained on its own: the two read together, or why not.
    Arms(Result<Box<crate::pipeline::arms::TwoArms>, String>),
    /// (side, generation, where a followed recording stands; `None` once it is finished)
    Live(usize, u64, Option<String>),
    /// A followed recording was closed: the finished log, which the run now explains.
    Finished(usize, u64, Box<crate::pipeline::LoadedLog>),
}

pub struct Worker {
    pub generation: u64,
    tx: Sender<Command>,
}

impl Worker {
    pub fn send(&self, c: Command) {
        let _ = self.tx.send(c);
    }
}

/// Start a run on its own thread; it stops when the Worker is dropped.
pub fn spawn(
    side: usize,
    generation: u64,
    job: Job,
    store: PathBuf,
    grounding: Option<PathBuf>,
    out: Sender<Msg>,
) -> Worker {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || run(side, generation, job, store, grounding, rx, out));
    Worker { generation, tx }
}

/// What a worker that follows a recording needs besides its run's inputs.
pub struct FollowSource {
    pub path: PathBuf,
    pub options: crate::log::LoadOptions,
    /// Finish after this long without new data (a writer that did not close the file).
    pub quiet: Duration,
}

/// Follow a recording on its own thread: explain it as it grows, then, once the writer
/// closes it, run the finished log as [`spawn`] would. Stops when the Worker is dropped.
pub fn spawn_follow(
    side: usize,
    generation: u64,
    source: FollowSource,
    inputs: crate::pipeline::RunInputs,
    store: PathBuf,
    grounding: Option<PathBuf>,
    out: Sender<Msg>,
) -> Worker {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        if let Some((job, at)) = follow(side, generation, &source, inputs, &rx, &out) {
            let _ = out.send(Msg::Finished(side, generation, Box::new(job.log.clone())));
            run_from(side, generation, job, store, grounding, rx, out, at);
        }
    });
    Worker { generation, tx }
}

/// The live part of [`spawn_follow`]: returns the finished log's job and the step the
/// user was at (`None`: following, so the end), or `None` when the UI has gone.
fn follow(
    side: usize,
    generation: u64,
    source: &FollowSource,
    inputs: crate::pipeline::RunInputs,
    rx: &Receiver<Command>,
    out: &Sender<Msg>,
) -> Option<(Job, Option<usize>)> {
    use crate::pipeline::live::Follower;
    let mut follower = Follower::new(
        &source.path,
        source.options.clone(),
        inputs.clone(),
        source.quiet,
    );
    let mut overlays: Option<Overlays> = None;
    let mut following = true;
    let camera = std::cell::Cell::new(0);
    let fail = |e: String| {
        let _ = out.send(Msg::Failed(side, generation, e));
    };
    loop {
        let mut moved = false;
        match rx.recv_timeout(Duration::from_millis(40)) {
            Ok(c) => moved = follow_command(follower.live_mut(), &c, &mut following, &camera, out),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return None,
        }
        if follower.live_mut().take_symbols().is_some() {
            moved = true;
        }
        let found = match follower.poll(following) {
            Ok(found) => found,
            Err(e) => {
                fail(format!("{e:#}"));
                return None;
            }
        };
        if let Some(why) = &found.restarted {
            let _ = out.send(Msg::Info(format!("{why}: explaining it from the start")));
            following = true;
        }
        if let Some((_, demo)) = found.updated {
            match overlays.as_mut() {
                Some(o) => o.set_demo(demo),
                None => {
                    let (o, problems) = Overlays::new(demo, &inputs.prior, None);
                    for p in problems {
                        let _ = out.send(Msg::Info(p));
                    }
                    overlays = Some(o);
                }
            }
            moved = true;
        }
        if let Some(e) = found.not_yet {
            if follower.live().stepper().is_none() {
                let _ = out.send(Msg::Busy(
                    side,
                    generation,
                    format!("waiting for the recording: {e}"),
                ));
            } else {
                let _ = out.send(Msg::Info(e));
            }
        }
        if let Some(o) = overlays.as_mut() {
            o.show_camera(camera.get());
        }
        if moved
            && !send_live(
                follower.live_mut(),
                overlays.as_mut(),
                following,
                side,
                generation,
                out,
            )
        {
            return None;
        }
        if let Some(ending) = found.ended {
            let at = (!following)
                .then(|| follower.live().stepper().map(|s| s.t()))
                .flatten();
            let _ = out.send(Msg::Busy(
                side,
                generation,
                "the recording is closed: explaining the whole log".into(),
            ));
            let finished = match follower.finish(ending) {
                Ok(f) => f,
                Err(e) => {
                    fail(format!("{e:#}"));
                    return None;
                }
            };
            if let Some(m) = finished.maps {
                let _ = out.send(Msg::Info(m));
            }
            let _ = out.send(Msg::Live(side, generation, None));
            return Some((finished.job.with_tags(vec!["workbench".into()]), at));
        }
    }
}

/// A viewer's command while following: steps and seeks within what has been explained
/// (stepping back leaves the newest step; going forward past it, or f, follows it
/// again); saving waits for the end. Whether the view moved.
fn follow_command(
    live: &mut crate::pipeline::live::LiveRun,
    c: &Command,
    following: &mut bool,
    camera: &std::cell::Cell<usize>,
    out: &Sender<Msg>,
) -> bool {
    let limit = live.limit();
    let Some(s) = live.stepper_mut() else {
        return false;
    };
    let t = s.t();
    let target = match c {
        Command::Forward(n) => t + n,
        Command::Back(n) => t.saturating_sub(*n),
        Command::Seek(to) => *to,
        Command::Live => usize::MAX,
        Command::Camera(i) => {
            camera.set(*i);
            return true;
        }
        Command::Save | Command::Export { .. } => {
            let _ = out.send(Msg::Info(
                "still recording: the run can be saved or exported once the writer closes the log"
                    .into(),
            ));
            return false;
        }
    };
    *following = target >= limit && !matches!(c, Command::Back(_));
    s.seek(target.min(limit));
    true
}

/// Send the view of a run being followed: its snapshot and where it stands against the
/// recording. False when the viewer has gone.
fn send_live(
    live: &mut crate::pipeline::live::LiveRun,
    overlays: Option<&mut Overlays>,
    following: bool,
    side: usize,
    generation: u64,
    out: &Sender<Msg>,
) -> bool {
    let limit = live.limit();
    let (Some(s), Some(overlays)) = (live.stepper_mut(), overlays) else {
        return true;
    };
    let snap = s.snapshot();
    let overlay = overlays.of(&snap);
    let newest = s.demo().times.last().copied().unwrap_or(0.0);
    let at = s
        .demo()
        .times
        .get(s.t().saturating_sub(1))
        .copied()
        .unwrap_or(0.0);
    let status = if following {
        format!(
            "LIVE: explained to {at:.2} s of {newest:.2} s recorded ({} samples behind: the prior's horizon and the velocity window)",
            s.len() - limit
        )
    } else {
        format!("recording: at {at:.2} s of {newest:.2} s (f: back to live)")
    };
    let _ = out.send(Msg::Live(side, generation, Some(status)));
    out.send(Msg::Snapshot(side, generation, Box::new((snap, overlay))))
        .is_ok()
}

#[allow(clippy::too_many_arguments)]
fn run(
    side: usize,
    generation: u64,
    job: Job,
    store: PathBuf,
    grounding: Option<PathBuf>,
    rx: Receiver<Command>,
    out: Sender<Msg>,
) {
    run_from(side, generation, job, store, grounding, rx, out, Some(0))
}

/// [`run`], starting at step `at` (`None`: the end).
#[allow(clippy::too_many_arguments)]
fn run_from(
    side: usize,
    generation: u64,
    job: Job,
    store: PathBuf,
    grounding: Option<PathBuf>,
    rx: Receiver<Command>,
    out: Sender<Msg>,
    at: Option<usize>,
) {
    let (demo, inputs) = (job.demo().clone(), &job.inputs);
    let Some(mut stepper) = prepared_stepper(side, generation, &job, &out) else {
        return;
    };
    // The whole log's symbols are read once the filter reaches its end: a second or more
    // on a long log, so the message line says how far that is.
    let reading_out = out.clone();
    // (started, last told), a few times a second at most.
    let times = std::sync::Mutex::new(None::<(Instant, Instant)>);
    stepper.tell_final_reading(std::sync::Arc::new(move |share: f64| {
        let Ok(mut times) = times.lock() else {
            return;
        };
        let (t0, last) = times.get_or_insert_with(|| (Instant::now(), Instant::now()));
        let elapsed = t0.elapsed().as_secs_f64();
        if share >= 1.0 {
            if elapsed >= 0.5 {
                let _ = reading_out.send(Msg::Info(format!(
                    "read the symbols of the whole log in {elapsed:.1} s"
                )));
            }
            *times = None;
        } else if elapsed >= 0.5 && share > 0.0 && last.elapsed() >= Duration::from_millis(200) {
            *last = Instant::now();
            let left = elapsed * (1.0 - share) / share;
            let _ = reading_out.send(Msg::Info(format!(
                "reading the symbols of the whole log: {:.0}% ({left:.0} s left)",
                100.0 * share
            )));
        }
    }));
    let (mut overlays, problems) =
        Overlays::loading(demo.clone(), &inputs.prior, grounding.as_deref());
    for p in problems {
        let _ = out.send(Msg::Info(p));
    }
    let camera = std::cell::Cell::new(0);
    let mut send = |s: &mut Stepper| {
        let snap = s.snapshot();
        overlays.show_camera(camera.get());
        let overlay = overlays.of(&snap);
        out.send(Msg::Snapshot(side, generation, Box::new((snap, overlay))))
            .is_ok()
    };
    let mut pending: Vec<Command> = Vec::new();
    match at {
        Some(0) => {
            if !send(&mut stepper) {
                return;
            }
        }
        Some(t) => pending.push(Command::Seek(t)),
        None => pending.push(Command::Seek(usize::MAX)),
    }
    loop {
        if pending.is_empty() {
            // While the symbols so far are read on another thread, look in on them.
            if stepper.is_reading() {
                match rx.recv_timeout(Duration::from_millis(50)) {
                    Ok(c) => pending.push(c),
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                        if stepper.refresh_symbols() && !send(&mut stepper) {
                            return;
                        }
                        continue;
                    }
                    Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
                }
            } else {
                match rx.recv() {
                    Ok(c) => pending.push(c),
                    Err(_) => return,
                }
            }
        }
        let (target, others) = merged_target(&stepper, &mut pending, &rx);
        for c in &others {
            if let Command::Camera(i) = c {
                camera.set(*i);
            }
        }
        // Long runs go in slices, showing progress and taking new commands between them.
        let mut last_sent = Instant::now();
        let mut interrupted = false;
        if target < stepper.t() {
            stepper.seek(target);
        } else {
            while stepper.t() < target {
                let slice = (target - stepper.t()).min(250);
                stepper.step(slice);
                match rx.try_recv() {
                    Ok(c) => {
                        pending.push(c);
                        interrupted = true;
                        break;
                    }
                    Err(TryRecvError::Disconnected) => return,
                    Err(TryRecvError::Empty) => {}
                }
                if last_sent.elapsed() > Duration::from_millis(100) {
                    if !send(&mut stepper) {
                        return;
                    }
                    last_sent = Instant::now();
                }
            }
        }
        if !send(&mut stepper) {
            return;
        }
        if interrupted {
            pending.extend(others);
            continue;
        }
        save_or_export(&job, &stepper, &store, others, &out);
    }
}

/// The job's stepper, its prior prepared while the viewer says how far that has got;
/// `None` (the viewer told why) when it cannot be.
fn prepared_stepper(side: usize, generation: u64, job: &Job, out: &Sender<Msg>) -> Option<Stepper> {
    let (demo, inputs) = (job.demo(), &job.inputs);
    let prior = inputs.prior.name();
    let what = if matches!(inputs.prior, PriorSpec::Attribution { .. }) {
        format!(
            "preparing the attribution prior: saliency of {} camera frames",
            demo.images.len()
        )
    } else {
        "preparing the baseline prior".to_string()
    };
    let _ = out.send(Msg::Busy(side, generation, what));
    // Saliency maps take a while: say how far they are, a few times a second.
    let last = std::sync::Mutex::new(Instant::now());
    let progress = |done: usize, total: usize| {
        let mut l = last.lock().unwrap();
        if l.elapsed() > Duration::from_millis(200) || done == total {
            *l = Instant::now();
            let _ = out.send(Msg::Busy(
                side,
                generation,
                format!("preparing the attribution prior: saliency of frame {done} of {total}"),
            ));
        }
    };
    match job.prepare(&progress).map(|p| job.stepper(p).started()) {
        Ok(s) => Some(s),
        Err(e) => {
            let _ = out.send(Msg::Failed(
                side,
                generation,
                format!("{prior} prior: {e:#}"),
            ));
            None
        }
    }
}

/// Every step command waiting merged into one target step; the other commands, in order.
fn merged_target(
    stepper: &Stepper,
    pending: &mut Vec<Command>,
    rx: &Receiver<Command>,
) -> (usize, Vec<Command>) {
    let mut target = stepper.t();
    let mut others = Vec::new();
    for c in pending
        .drain(..)
        .chain(std::iter::from_fn(|| rx.try_recv().ok()))
    {
        match c {
            Command::Forward(n) => target = (target + n).min(stepper.len()),
            Command::Back(n) => target = target.saturating_sub(n),
            Command::Seek(t) => target = t.min(stepper.len()),
            Command::Live => target = stepper.len(),
            other => others.push(other),
        }
    }
    (target, others)
}

/// Save or export the run (at its end) as the commands ask, telling the viewer how it went.
fn save_or_export(
    job: &Job,
    stepper: &Stepper,
    store: &std::path::Path,
    commands: Vec<Command>,
    out: &Sender<Msg>,
) {
    for c in commands {
        let msg = match c {
            Command::Save => {
                let saved = record_of(job, stepper).and_then(|r| {
                    let dir = crate::session::Store::new(store).save(&r)?;
                    Ok(format!("saved run {} to {}", r.id, dir.display()))
                });
                let _ = out.send(match saved {
                    Ok(m) => Msg::Saved(m),
                    Err(e) => Msg::Info(format!("{e:#}")),
                });
                continue;
            }
            Command::Export { what, format, path } => record_of(job, stepper).and_then(|r| {
                export::write(&r, what, format, &path)?;
                Ok(format!("wrote {}", path.display()))
            }),
            _ => continue,
        };
        let _ = out.send(Msg::Info(msg.unwrap_or_else(|e| format!("{e:#}"))));
    }
}

/// The finished run as a record, as `funnel run` would store it.
fn record_of(job: &Job, s: &Stepper) -> anyhow::Result<RunRecord> {
    Ok(job.record(s.result()?))
}

/// List the store on a thread of its own, for the compare view; the rows (or why not)
/// come back as [`Msg::Compare`].
pub fn list_store(store: std::path::PathBuf, tx: Sender<Msg>) {
    use super::state::CompareRow;
    std::thread::spawn(move || {
        let (rows, problems) = match crate::session::Store::new(&store).list() {
            Ok(l) => (
                l.runs
                    .iter()
                    .map(|r| CompareRow {
                        id: r.id.clone(),
                        prior: r.spec.prior.clone(),
                        particles: r.spec.particles,
                        seed: r.spec.seed,
                        n_eff_mean: r.summary.n_eff.mean,
                        k: r.summary.k,
                        f1: r.score.as_ref().map(|s| s.f1),
                        runtime_s: r.runtime_s(),
                        tags: r.tags.join(","),
                        log: r.spec.log.clone(),
                    })
                    .collect(),
                l.problems
                    .iter()
                    .map(|p| format!("{}: {}", p.path, p.error))
                    .collect(),
            ),
            Err(e) => (Vec::new(), vec![format!("{e:#}")]),
        };
        let _ = tx.send(Msg::Compare(rows, problems));
    });
}

/// Fit the linear-Gaussian baseline (velocity form, K by BIC up to 20) to `demo` on a
/// thread of its own; its segments come back as [`Msg::Baseline`].
pub fn fit_baseline(demo: Arc<crate::log::Demo>, tx: Sender<Msg>) {
    std::thread::spawn(move || {
        let r = crate::pipeline::overlay::baseline_timeline(&demo).map_err(|e| format!("{e:#}"));
        let _ = tx.send(Msg::Baseline(r));
    });
}

/// Explain each arm of a two-armed job on its own, as `funnel run` does, on a thread of
/// its own; the two read together come back as [`Msg::Arms`].
pub fn explain_arms(job: Job, tx: Sender<Msg>) {
    std::thread::spawn(move || {
        let r = match crate::pipeline::arms::explain_each(&job, |arm, _| arm.explain(|_| {})) {
            None => Err("the modelled joints are not two arms that both move".to_string()),
            Some(r) => r.map(Box::new).map_err(|e| format!("{e:#}")),
        };
        let _ = tx.send(Msg::Arms(r));
    });
}

/// Read every episode of a LeRobot dataset together, as `funnel dataset` does (runs found
/// in the store are not explained again, new ones are stored), on a thread of its own;
/// the summary comes back as [`Msg::Dataset`].
pub fn read_dataset(spec: crate::session::dataset::DatasetSpec, store: PathBuf, tx: Sender<Msg>) {
    std::thread::spawn(move || {
        let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
        let store = crate::session::Store::new(store);
        let r = crate::session::dataset::run(Some(&store), &spec, jobs, |_, _| {})
            .map(|report| Box::new(report.summary))
            .map_err(|e| format!("{e:#}"));
        let _ = tx.send(Msg::Dataset(r));
    });
}
