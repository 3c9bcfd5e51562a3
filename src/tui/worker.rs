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
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub enum Command {
    Forward(usize),
    Back(usize),
    Seek(usize),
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
    let (demo, inputs) = (job.demo().clone(), &job.inputs);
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
    let mut stepper = match job.prepare(&progress).map(|p| job.stepper(p).started()) {
        Ok(s) => s,
        Err(e) => {
            let _ = out.send(Msg::Failed(
                side,
                generation,
                format!("{prior} prior: {e:#}"),
            ));
            return;
        }
    };
    let grounding = grounding.and_then(|dir| match crate::grounding::load_grounding(&dir, None) {
        Ok(g) => Some(g),
        Err(e) => {
            let _ = out.send(Msg::Info(format!("grounding: {e:#}")));
            None
        }
    });
    let (mut overlays, problem) = Overlays::new(demo.clone(), &inputs.prior, grounding);
    if let Some(p) = problem {
        let _ = out.send(Msg::Info(p));
    }
    let mut send = |s: &mut Stepper| {
        let snap = s.snapshot();
        let overlay = overlays.of(&snap);
        out.send(Msg::Snapshot(side, generation, Box::new((snap, overlay))))
            .is_ok()
    };
    if !send(&mut stepper) {
        return;
    }
    let mut pending: Vec<Command> = Vec::new();
    loop {
        if pending.is_empty() {
            match rx.recv() {
                Ok(c) => pending.push(c),
                Err(_) => return,
            }
        }
        // Merge every step command waiting into one target step.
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
                other => others.push(other),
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
        for c in others {
            let msg = match c {
                Command::Save => {
                    let saved = record_of(&job, &stepper).and_then(|r| {
                        let dir = crate::session::Store::new(&store).save(&r)?;
                        Ok(format!("saved run {} to {}", r.id, dir.display()))
                    });
                    let _ = out.send(match saved {
                        Ok(m) => Msg::Saved(m),
                        Err(e) => Msg::Info(format!("{e:#}")),
                    });
                    continue;
                }
                Command::Export { what, format, path } => record_of(&job, &stepper).and_then(|r| {
                    export::write(&r, what, format, &path)?;
                    Ok(format!("wrote {}", path.display()))
                }),
                _ => continue,
            };
            let _ = out.send(Msg::Info(msg.unwrap_or_else(|e| format!("{e:#}"))));
        }
    }
}

/// The finished run as a record, as `funnel run` would store it.
fn record_of(job: &Job, s: &Stepper) -> anyhow::Result<RunRecord> {
    let mut r = job.record(s.result()?);
    r.tags = vec!["workbench".into()];
    Ok(r)
}
