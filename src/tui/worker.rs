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
    serving_thread(side, generation, store, grounding, out, move |to| {
        if let Some(run) = FinishedRun::start(job, &to) {
            to.serve(Serving::Finished(Box::new(run)), Vec::new());
        }
    })
}

/// A worker's thread running `body` with its end of the channels; it stops when the
/// Worker is dropped.
fn serving_thread(
    side: usize,
    generation: u64,
    store: PathBuf,
    grounding: Option<PathBuf>,
    out: Sender<Msg>,
    body: impl FnOnce(Serve) + Send + 'static,
) -> Worker {
    let (tx, rx) = std::sync::mpsc::channel();
    let to = Serve {
        side,
        generation,
        store,
        grounding,
        rx,
        out,
    };
    std::thread::spawn(move || body(to));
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
/// closes it, the finished log as [`spawn`] would, in the same loop. Stops when the
/// Worker is dropped.
pub fn spawn_follow(
    side: usize,
    generation: u64,
    source: FollowSource,
    inputs: crate::pipeline::RunInputs,
    store: PathBuf,
    grounding: Option<PathBuf>,
    out: Sender<Msg>,
) -> Worker {
    serving_thread(side, generation, store, grounding, out, move |to| {
        let live = LiveView {
            follower: crate::pipeline::live::Follower::new(
                &source.path,
                source.options.clone(),
                inputs,
                source.quiet,
            ),
            overlays: None,
            following: true,
        };
        to.serve(Serving::Live(Box::new(live)), Vec::new());
    })
}

/// A worker's side of the channels and where it keeps runs.
struct Serve {
    side: usize,
    generation: u64,
    store: PathBuf,
    grounding: Option<PathBuf>,
    rx: Receiver<Command>,
    out: Sender<Msg>,
}

/// The run a worker serves: a finished log's, or a recording's while it is written (which
/// becomes a finished log's when the writer closes it).
enum Serving {
    Finished(Box<FinishedRun>),
    Live(Box<LiveView>),
}

struct FinishedRun {
    job: Job,
    stepper: Stepper,
    overlays: Overlays,
}

struct LiveView {
    follower: crate::pipeline::live::Follower,
    /// Made once the recording has its first samples.
    overlays: Option<Overlays>,
    /// At the newest step explained, and staying with it.
    following: bool,
}

impl FinishedRun {
    /// The job's run, its prior prepared and its overlays loaded, told to the viewer as
    /// it goes; `None` (the viewer told why) when the prior cannot be prepared.
    fn start(job: Job, to: &Serve) -> Option<FinishedRun> {
        let mut stepper = prepared_stepper(to.side, to.generation, &job, &to.out)?;
        tell_reading(&mut stepper, to.out.clone());
        let (overlays, problems) = Overlays::loading(
            job.demo().clone(),
            &job.inputs.prior,
            to.grounding.as_deref(),
        );
        for p in problems {
            let _ = to.out.send(Msg::Info(p));
        }
        Some(FinishedRun {
            job,
            stepper,
            overlays,
        })
    }
}

/// The whole log's symbols are read once the filter reaches its end: a second or more on
/// a long log, so the message line says how far that is, a few times a second at most.
fn tell_reading(stepper: &mut Stepper, out: Sender<Msg>) {
    // (started, last told)
    let times = std::sync::Mutex::new(None::<(Instant, Instant)>);
    stepper.tell_final_reading(std::sync::Arc::new(move |share: f64| {
        let Ok(mut times) = times.lock() else {
            return;
        };
        let (t0, last) = times.get_or_insert_with(|| (Instant::now(), Instant::now()));
        let elapsed = t0.elapsed().as_secs_f64();
        if share >= 1.0 {
            if elapsed >= 0.5 {
                let _ = out.send(Msg::Info(format!(
                    "read the symbols of the whole log in {elapsed:.1} s"
                )));
            }
            *times = None;
        } else if elapsed >= 0.5 && share > 0.0 && last.elapsed() >= Duration::from_millis(200) {
            *last = Instant::now();
            let left = elapsed * (1.0 - share) / share;
            let _ = out.send(Msg::Info(format!(
                "reading the symbols of the whole log: {:.0}% ({left:.0} s left)",
                100.0 * share
            )));
        }
    }));
}

impl Serve {
    /// Send a snapshot of `stepper` with its overlays of `camera`. False when the viewer
    /// has gone.
    fn snapshot(&self, stepper: &mut Stepper, overlays: &mut Overlays, camera: usize) -> bool {
        let snap = stepper.snapshot();
        overlays.show_camera(camera);
        let overlay = overlays.of(&snap);
        self.out
            .send(Msg::Snapshot(
                self.side,
                self.generation,
                Box::new((snap, overlay)),
            ))
            .is_ok()
    }

    /// The one loop of a worker, for a finished log and a followed recording alike, with
    /// one set of command rules: every step command waiting is merged into one target
    /// within what can be shown (the whole log; while recording, what has been explained,
    /// and a target at its end follows the newest step), the camera is switched, and
    /// saving and exporting wait for a finished log. `pending` commands go first.
    fn serve(&self, mut serving: Serving, mut pending: Vec<Command>) {
        let mut camera = 0;
        if let Serving::Finished(run) = &mut serving {
            if !self.snapshot(&mut run.stepper, &mut run.overlays, camera) {
                return;
            }
        }
        loop {
            if pending.is_empty() {
                // A recording and a reading of the symbols are looked in on while waiting.
                let wait = match &serving {
                    Serving::Live(_) => Some(Duration::from_millis(40)),
                    Serving::Finished(run) if run.stepper.is_reading() => {
                        Some(Duration::from_millis(50))
                    }
                    Serving::Finished(_) => None,
                };
                match wait {
                    Some(d) => match self.rx.recv_timeout(d) {
                        Ok(c) => pending.push(c),
                        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
                    },
                    None => match self.rx.recv() {
                        Ok(c) => pending.push(c),
                        Err(_) => return,
                    },
                }
            }
            let next = match &mut serving {
                Serving::Finished(run) => self.serve_finished(run, &mut pending, &mut camera),
                Serving::Live(live) => self.serve_live(live, &mut pending, &mut camera),
            };
            match next {
                Next::Stay => {}
                Next::Stop => return,
                Next::Closed(ending, at) => {
                    let Serving::Live(live) = serving else {
                        unreachable!("only a recording is closed")
                    };
                    let Some(run) = self.finish(*live, ending) else {
                        return;
                    };
                    serving = Serving::Finished(Box::new(run));
                    pending.insert(0, Command::Seek(at.unwrap_or(usize::MAX)));
                }
            }
        }
    }

    /// A finished log's turn: run to the target in slices (showing progress, taking new
    /// commands between them), then save or export as asked.
    fn serve_finished(
        &self,
        run: &mut FinishedRun,
        pending: &mut Vec<Command>,
        camera: &mut usize,
    ) -> Next {
        let FinishedRun {
            job,
            stepper,
            overlays,
        } = run;
        if pending.is_empty() {
            // Waited while the symbols so far are read on another thread.
            if stepper.refresh_symbols() && !self.snapshot(stepper, overlays, *camera) {
                return Next::Stop;
            }
            return Next::Stay;
        }
        let len = stepper.len();
        let Merged { target, others, .. } = merged_target(stepper.t(), len, pending, &self.rx);
        let camera = camera_asked(&others, camera);
        let mut last_sent = Instant::now();
        let mut interrupted = false;
        if target < stepper.t() {
            stepper.seek(target);
        } else {
            while stepper.t() < target {
                let slice = (target - stepper.t()).min(250);
                stepper.step(slice);
                match self.rx.try_recv() {
                    Ok(c) => {
                        pending.push(c);
                        interrupted = true;
                        break;
                    }
                    Err(TryRecvError::Disconnected) => return Next::Stop,
                    Err(TryRecvError::Empty) => {}
                }
                if last_sent.elapsed() > Duration::from_millis(100) {
                    if !self.snapshot(stepper, overlays, camera) {
                        return Next::Stop;
                    }
                    last_sent = Instant::now();
                }
            }
        }
        if !self.snapshot(stepper, overlays, camera) {
            return Next::Stop;
        }
        if interrupted {
            pending.extend(others);
        } else {
            save_or_export(job, stepper, &self.store, others, &self.out);
        }
        Next::Stay
    }

    /// A recording's turn: the commands within what has been explained, then what the
    /// recording has gained; once its writer closes it, the finished log's run.
    fn serve_live(
        &self,
        view: &mut LiveView,
        pending: &mut Vec<Command>,
        camera: &mut usize,
    ) -> Next {
        let (side, generation, out) = (self.side, self.generation, &self.out);
        let fail = |e: String| {
            let _ = out.send(Msg::Failed(side, generation, e));
        };
        let mut moved = false;
        let limit = view.follower.live().limit();
        match view.follower.live_mut().stepper_mut() {
            Some(s) => {
                let m = merged_target(s.t(), limit, pending, &self.rx);
                let before = *camera;
                moved |= camera_asked(&m.others, camera) != before;
                if m.stepped {
                    view.following = m.target >= limit && !m.back;
                    s.seek(m.target.min(limit));
                    moved = true;
                }
                let others = m.others;
                if others
                    .iter()
                    .any(|c| matches!(c, Command::Save | Command::Export { .. }))
                {
                    let _ = out.send(Msg::Info(
                        "still recording: the run can be saved or exported once the writer closes the log"
                            .into(),
                    ));
                }
            }
            // Nothing explained yet: nothing to step through.
            None => pending.clear(),
        }
        if view.follower.live_mut().take_symbols().is_some() {
            moved = true;
        }
        let found = match view.follower.poll(view.following) {
            Ok(found) => found,
            Err(e) => {
                fail(format!("{e:#}"));
                return Next::Stop;
            }
        };
        if let Some(why) = &found.restarted {
            let _ = out.send(Msg::Info(format!("{why}: explaining it from the start")));
            view.following = true;
        }
        if let Some((_, demo)) = found.updated {
            match view.overlays.as_mut() {
                Some(o) => o.set_demo(demo),
                None => {
                    let (o, problems) =
                        Overlays::new(demo, &view.follower.live().inputs().prior, None);
                    for p in problems {
                        let _ = out.send(Msg::Info(p));
                    }
                    view.overlays = Some(o);
                }
            }
            moved = true;
        }
        if let Some(e) = found.not_yet {
            if view.follower.live().stepper().is_none() {
                let _ = out.send(Msg::Busy(
                    side,
                    generation,
                    format!("waiting for the recording: {e}"),
                ));
            } else {
                let _ = out.send(Msg::Info(e));
            }
        }
        if moved && !self.live_snapshot(view, *camera) {
            return Next::Stop;
        }
        let Some(ending) = found.ended else {
            return Next::Stay;
        };
        let at = (!view.following)
            .then(|| view.follower.live().stepper().map(|s| s.t()))
            .flatten();
        let _ = out.send(Msg::Busy(
            side,
            generation,
            "the recording is closed: explaining the whole log".into(),
        ));
        Next::Closed(ending, at)
    }

    /// A closed recording's finished log, explained as a whole: the run served from now
    /// on; `None` (the viewer told why) when it cannot be.
    fn finish(&self, view: LiveView, ending: crate::pipeline::live::Ending) -> Option<FinishedRun> {
        let (side, generation, out) = (self.side, self.generation, &self.out);
        let finished = match view.follower.finish(ending) {
            Ok(f) => f,
            Err(e) => {
                let _ = out.send(Msg::Failed(side, generation, format!("{e:#}")));
                return None;
            }
        };
        if let Some(m) = finished.maps {
            let _ = out.send(Msg::Info(m));
        }
        let _ = out.send(Msg::Live(side, generation, None));
        let job = finished.job.with_tags(vec!["workbench".into()]);
        let _ = out.send(Msg::Finished(side, generation, Box::new(job.log.clone())));
        FinishedRun::start(job, self)
    }

    /// The view of a recording: its snapshot and where it stands against what has been
    /// recorded. False when the viewer has gone.
    fn live_snapshot(&self, view: &mut LiveView, camera: usize) -> bool {
        let live = view.follower.live_mut();
        let limit = live.limit();
        let (Some(s), Some(overlays)) = (live.stepper_mut(), view.overlays.as_mut()) else {
            return true;
        };
        let newest = s.demo().times.last().copied().unwrap_or(0.0);
        let at = s
            .demo()
            .times
            .get(s.t().saturating_sub(1))
            .copied()
            .unwrap_or(0.0);
        let status = if view.following {
            format!(
                "LIVE: explained to {at:.2} s of {newest:.2} s recorded ({} samples behind: the prior's horizon and the velocity window)",
                s.len() - limit
            )
        } else {
            format!("recording: at {at:.2} s of {newest:.2} s (f: back to live)")
        };
        let _ = self
            .out
            .send(Msg::Live(self.side, self.generation, Some(status)));
        self.snapshot(s, overlays, camera)
    }
}

/// The camera the commands ask for last (kept in `camera`), else the one in view.
fn camera_asked(commands: &[Command], camera: &mut usize) -> usize {
    for c in commands {
        if let Command::Camera(i) = c {
            *camera = *i;
        }
    }
    *camera
}

/// What a worker's loop does after a turn.
enum Next {
    Stay,
    Stop,
    /// The recording was closed: serve its finished run from this step (`None`: its end).
    Closed(crate::pipeline::live::Ending, Option<usize>),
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

/// Every step command waiting merged into one target step from `t`, within `len`.
struct Merged {
    target: usize,
    /// Whether there was a step command, and the last was a step back.
    stepped: bool,
    back: bool,
    /// The other commands, in order.
    others: Vec<Command>,
}

fn merged_target(
    t: usize,
    len: usize,
    pending: &mut Vec<Command>,
    rx: &Receiver<Command>,
) -> Merged {
    let mut m = Merged {
        target: t,
        stepped: false,
        back: false,
        others: Vec::new(),
    };
    for c in pending
        .drain(..)
        .chain(std::iter::from_fn(|| rx.try_recv().ok()))
    {
        m.target = match c {
            Command::Forward(n) => (m.target + n).min(len),
            Command::Back(n) => m.target.saturating_sub(n),
            Command::Seek(t) => t.min(len),
            Command::Live => len,
            other => {
                m.others.push(other);
                continue;
            }
        };
        m.stepped = true;
        m.back = matches!(c, Command::Back(_));
    }
    m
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
