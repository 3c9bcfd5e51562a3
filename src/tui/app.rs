//! The workbench's logic without a terminal: how it starts, its state, its workers, and
//! what each key, prompt and click does.

mod views;

use super::graphics;
use super::keymap::{self, Action};
use super::state::{self, Mode, PromptKind, State, SPEEDS};
use super::theme::ColorMode;
use super::view;
use super::worker::{self, Command, Msg, Worker};
use crate::log::Demo;
use crate::pipeline::{Job, LoadedLog, PriorSpec, RunInputs};
use crate::session::export::{Format, What};
use anyhow::{anyhow, bail, Result};
use ratatui::crossterm::event::{KeyCode, KeyEventKind, MouseButton, MouseEventKind};
use ratatui::crossterm::terminal;
use std::path::PathBuf;
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::time::Duration;

/// How the workbench starts.
pub struct Options {
    /// The log (its hash is what saved runs record): read already, or to be read with
    /// the workbench on screen.
    pub log: Opening,
    pub inputs: RunInputs,
    pub store: PathBuf,
    pub color: ColorMode,
    pub mouse: bool,
    pub images: graphics::ImageMode,
    /// Grounding networks whose goals are drawn on the camera image.
    pub grounding: Option<PathBuf>,
}

/// Where the workbench's log comes from.
pub enum Opening {
    Loaded(LoadedLog),
    /// Read it after the screen opens, showing how far reading has got (a long log
    /// takes seconds; the user sees the workbench start at once and may quit).
    Read {
        path: PathBuf,
        options: crate::log::LoadOptions,
    },
    /// A log still being recorded: explained as it grows (see [`worker::spawn_follow`]).
    Follow {
        path: PathBuf,
        options: crate::log::LoadOptions,
        /// Finish after this long without new data.
        quiet: Duration,
    },
}

/// The workbench's logic without a terminal: state, workers, and what each key does.
pub struct App {
    pub state: State,
    log: LoadedLog,
    demo: Arc<Demo>,
    workers: Vec<Option<Worker>>,
    generation: u64,
    tx: Sender<Msg>,
    carry: f64,
    pub quit: bool,
    pub grounding: Option<PathBuf>,
    /// The recording being followed, until its writer closes it.
    following: Option<(PathBuf, crate::log::LoadOptions, Duration)>,
    /// Where the log was read from, and how: a dataset's other episodes are read the same
    /// way (the dataset view).
    source: Option<(PathBuf, crate::log::LoadOptions)>,
    /// The B side's own log when it shows another episode than A (the dataset view's `b`).
    b_log: Option<LoadedLog>,
}

/// The other prior, for A/B mode.
fn other_prior(p: &PriorSpec) -> PriorSpec {
    match p {
        PriorSpec::Baseline => PriorSpec::parse("attribution").expect("known prior"),
        PriorSpec::Attribution { .. } => PriorSpec::Baseline,
    }
}

/// Export format from a file name's extension.
fn format_of(path: &std::path::Path) -> Result<Format> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => Ok(Format::Csv),
        Some("json") => Ok(Format::Json),
        Some("py") => Ok(Format::Python),
        Some("parquet") => Ok(Format::Parquet),
        Some("mcap") => Ok(Format::Mcap),
        _ => bail!(
            "{}: name a .csv, .json, .py, .parquet or .mcap file",
            path.display()
        ),
    }
}

impl App {
    pub fn new(
        log: LoadedLog,
        inputs: RunInputs,
        store: PathBuf,
        mouse: bool,
        tx: Sender<Msg>,
    ) -> Self {
        Self::with_grounding(log, inputs, store, mouse, None, tx)
    }

    /// [`App::new`], drawing the goals of the grounding networks in `grounding`.
    pub fn with_grounding(
        log: LoadedLog,
        inputs: RunInputs,
        store: PathBuf,
        mouse: bool,
        grounding: Option<PathBuf>,
        tx: Sender<Msg>,
    ) -> Self {
        let demo = log.demo.clone();
        let name = demo.source.file_name().map_or_else(
            || demo.source.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let mut state = State::new(name, inputs, store, mouse);
        state.execution =
            crate::grounding::executor::LoggedExecution::of(&demo).map(|e| e.summary());
        state.camera_note = demo.robot.joint_space.then(|| {
            "no goals drawn: the log has no robot description, so goals cannot be placed in the image (give --urdf FILE)".into()
        });
        let mut app = App {
            state,
            log,
            demo,
            workers: vec![None, None],
            generation: 0,
            tx,
            carry: 0.0,
            quit: false,
            grounding,
            following: None,
            source: None,
            b_log: None,
        };
        app.restart(0);
        app
    }

    /// The workbench on a recording still being written, whose whole records so far are
    /// `log`: the run follows it as it grows.
    #[allow(clippy::too_many_arguments)]
    pub fn following(
        log: LoadedLog,
        path: PathBuf,
        options: crate::log::LoadOptions,
        quiet: Duration,
        inputs: RunInputs,
        store: PathBuf,
        mouse: bool,
        grounding: Option<PathBuf>,
        tx: Sender<Msg>,
    ) -> Self {
        let mut app = Self::with_grounding(log, inputs, store, mouse, grounding, tx);
        app.following = Some((path, options, quiet));
        app.restart(0);
        app
    }

    fn restart(&mut self, side: usize) {
        self.generation += 1;
        let inputs = if side == 0 {
            self.state.a.inputs.clone()
        } else {
            self.state.b.as_ref().expect("B is on").inputs.clone()
        };
        let s = if side == 0 {
            &mut self.state.a
        } else {
            self.state.b.as_mut().expect("B is on")
        };
        *s = state::Side::new(inputs.clone());
        if let (0, Some((path, options, quiet))) = (side, &self.following) {
            self.workers[0] = Some(worker::spawn_follow(
                0,
                self.generation,
                worker::FollowSource {
                    path: path.clone(),
                    options: options.clone(),
                    quiet: *quiet,
                },
                inputs,
                self.state.store.clone(),
                self.grounding.clone(),
                self.tx.clone(),
            ));
            return;
        }
        let log = match (side, &self.b_log) {
            (1, Some(b)) => b.clone(),
            _ => self.log.clone(),
        };
        self.workers[side] = Some(worker::spawn(
            side,
            self.generation,
            Job::new(log, inputs).with_tags(vec!["workbench".into()]),
            self.state.store.clone(),
            self.grounding.clone(),
            self.tx.clone(),
        ));
    }

    fn send_all(&mut self, c: Command) {
        for (i, w) in self.workers.iter().enumerate() {
            if let Some(w) = w {
                w.send(c.clone());
                let side = if i == 0 {
                    Some(&mut self.state.a)
                } else {
                    self.state.b.as_mut()
                };
                if let Some(s) = side {
                    s.in_flight = true;
                }
            }
        }
    }

    /// Peaks of the A run, for jumping between them.
    fn peaks(&self) -> Vec<usize> {
        self.state
            .a
            .snap
            .as_ref()
            .and_then(|s| s.so_far.as_ref())
            .map(|s| s.symbols.peaks.clone())
            .unwrap_or_default()
    }

    /// Apply a message; returns whether the screen changed.
    pub fn handle(&mut self, msg: Msg) -> bool {
        match msg {
            Msg::Key(k) if k.kind != KeyEventKind::Release => self.key(k),
            Msg::Key(_) => false,
            Msg::Mouse(m) => self.mouse(m),
            Msg::Resize => true,
            Msg::Snapshot(side, g, snap) => {
                let Some(s) = self.side_of(side, g) else {
                    return false;
                };
                s.busy = None;
                s.in_flight = false;
                let (run, overlay) = *snap;
                s.snap = Some(view::ShownRun::update(s.snap.take(), run, overlay));
                if self.state.playing && self.state.a.snap.as_ref().is_some_and(|s| s.done) {
                    self.state.playing = false;
                }
                true
            }
            Msg::Busy(side, g, what) => {
                let Some(s) = self.side_of(side, g) else {
                    return false;
                };
                s.busy = Some(what);
                true
            }
            Msg::Failed(side, g, e) => {
                let Some(s) = self.side_of(side, g) else {
                    return false;
                };
                s.busy = None;
                s.error = Some(e);
                true
            }
            Msg::Info(m) => {
                self.state.message = Some(m);
                true
            }
            Msg::Saved(m) => {
                self.state.unsaved_rerun = false;
                self.state.message = Some(m);
                true
            }
            Msg::Baseline(r) => {
                match r {
                    Ok(b) => self.state.baseline = Some(b),
                    Err(e) => self.state.message = Some(format!("baseline: {e}")),
                }
                true
            }
            Msg::Live(side, g, status) => {
                let Some(s) = self.side_of(side, g) else {
                    return false;
                };
                s.live = status;
                true
            }
            Msg::Finished(side, g, log) => {
                if self.side_of(side, g).is_none() {
                    return false;
                }
                self.demo = log.demo.clone();
                self.log = *log;
                self.following = None;
                self.state.message = Some(
                    "the recording is closed: the run now explains the whole log, as `funnel run` on it would".into(),
                );
                true
            }
            Msg::Dataset(r) => {
                let view = &mut self.state.dataset;
                view.loading = false;
                match r {
                    Ok(summary) => {
                        let mut rows = summary.episodes;
                        rows.sort_by(|a, b| {
                            b.distance.cmp(&a.distance).then(a.episode.cmp(&b.episode))
                        });
                        view.rows = rows;
                        view.task = summary.task_program.program;
                        view.shared = (summary.task_program.shared_by, summary.task_program.of);
                        view.error = None;
                    }
                    Err(e) => view.error = Some(e),
                }
                true
            }
            Msg::Arms(r) => {
                self.state.arms = Some(r.map(|b| *b));
                true
            }
            Msg::Compare(rows, problems) => {
                self.state.compare.rows = rows;
                self.state.compare.problems = problems;
                self.state.compare.loading = false;
                true
            }
        }
    }

    fn side_of(&mut self, side: usize, generation: u64) -> Option<&mut state::Side> {
        if self.workers.get(side)?.as_ref()?.generation != generation {
            return None;
        }
        if side == 0 {
            Some(&mut self.state.a)
        } else {
            self.state.b.as_mut()
        }
    }

    /// While playing: the steps due since the last tick, to every run in lockstep.
    pub fn tick(&mut self, dt: Duration) {
        if !self.state.playing || self.state.sides().any(|s| s.in_flight) {
            return;
        }
        self.carry += self.state.speed * dt.as_secs_f64();
        let n = self.carry.floor() as usize;
        if n > 0 {
            self.carry -= n as f64;
            self.send_all(Command::Forward(n));
        }
    }

    fn key(&mut self, k: ratatui::crossterm::event::KeyEvent) -> bool {
        if self.state.prompt.is_some() {
            self.prompt_key(k.code);
            return true;
        }
        let action = keymap::action_of(&k);
        self.state.message = None;
        match self.state.mode {
            // Any key closes the help.
            Mode::Help => {
                self.state.mode = Mode::Main;
                return true;
            }
            Mode::Compare => return self.compare_key(k.code, action),
            Mode::Dataset => return self.dataset_key(k.code, action),
            Mode::Main => {}
        }
        let Some(action) = action else { return false };
        if action != Action::Quit {
            self.state.quit_armed = false;
        }
        self.act(action);
        true
    }

    /// A key while a prompt is open: edit it, submit it (Enter) or close it (Esc).
    fn prompt_key(&mut self, code: KeyCode) {
        let Some((kind, text)) = self.state.prompt.as_mut() else {
            return;
        };
        match code {
            KeyCode::Esc => self.state.prompt = None,
            KeyCode::Backspace => {
                text.pop();
            }
            KeyCode::Enter => {
                let (kind, text) = (kind.clone(), text.clone());
                self.state.prompt = None;
                self.submit(kind, text.trim());
            }
            KeyCode::Char(c) => text.push(c),
            _ => {}
        }
    }

    /// What an action of the main view does.
    fn act(&mut self, action: Action) {
        match action {
            Action::Quit => self.quit_unless_unsaved(),
            Action::Close => {
                self.state.message = Some("Esc closes views and prompts; q quits".into());
            }
            Action::Help => self.state.mode = Mode::Help,
            Action::Forward(n) => self.send_all(Command::Forward(n)),
            Action::Back(n) => self.send_all(Command::Back(n)),
            Action::PlayPause => {
                self.state.playing = !self.state.playing;
                self.carry = 0.0;
                if self.state.playing && self.state.a.snap.as_ref().is_some_and(|s| s.done) {
                    self.send_all(Command::Seek(0));
                }
            }
            Action::Faster => self.change_speed(true),
            Action::Slower => self.change_speed(false),
            Action::Start => self.send_all(Command::Seek(0)),
            Action::End => self.send_all(Command::Seek(usize::MAX)),
            Action::NextPeak => self.jump_to_peak(true),
            Action::PrevPeak => self.jump_to_peak(false),
            Action::JumpTime => self.state.prompt = Some((PromptKind::Time, String::new())),
            Action::Settings => self.state.prompt = Some((PromptKind::Settings, String::new())),
            Action::ExportTrace => {
                self.state.prompt = Some((PromptKind::ExportTrace, "trace.csv".into()))
            }
            Action::ExportProgram => {
                self.state.prompt = Some((PromptKind::ExportProgram, "program.py".into()))
            }
            Action::NextJoint | Action::PrevJoint => {
                let d = self.demo.dof().max(1);
                self.state.joint = if action == Action::NextJoint {
                    (self.state.joint + 1) % d
                } else {
                    (self.state.joint + d - 1) % d
                };
            }
            Action::Live => self.go_live(),
            Action::NextCamera => {
                let cameras = 1 + self.demo.other_cameras.len();
                if cameras == 1 {
                    self.state.message = Some("the recording has one camera".into());
                } else {
                    self.state.camera = (self.state.camera + 1) % cameras;
                    self.send_all(Command::Camera(self.state.camera));
                }
            }
            Action::ToggleAb => self.toggle_ab(),
            Action::Save => {
                self.state.message = Some("saving...".into());
                if let Some(w) = &self.workers[0] {
                    w.send(Command::Save);
                }
            }
            Action::Compare => self.open_compare(),
            Action::ToggleBaseline => self.toggle_baseline(),
            Action::ToggleArms => self.toggle_arms(),
            Action::Dataset => self.open_dataset(),
            Action::ToggleMouse => {
                self.state.mouse = !self.state.mouse;
                self.state.message = Some(format!(
                    "mouse {}",
                    if self.state.mouse {
                        "on"
                    } else {
                        "off: the terminal selects text"
                    }
                ));
            }
        }
    }

    /// q quits, unless a rerun is unsaved: then the first q says so and the second quits.
    fn quit_unless_unsaved(&mut self) {
        if self.state.unsaved_rerun && !self.state.quit_armed {
            self.state.quit_armed = true;
            self.state.message =
                Some("a rerun is not saved: s saves it, q again quits without saving".into());
        } else {
            self.quit = true;
        }
    }

    fn change_speed(&mut self, faster: bool) {
        let i = SPEEDS
            .iter()
            .position(|&s| s >= self.state.speed)
            .unwrap_or(SPEEDS.len() - 1);
        let j = if faster {
            (i + 1).min(SPEEDS.len() - 1)
        } else {
            i.saturating_sub(1)
        };
        self.state.speed = SPEEDS[j];
    }

    /// To the step after the next (or previous) confirmed N_eff peak.
    fn jump_to_peak(&mut self, next: bool) {
        let t = self.state.t();
        let peaks = self.peaks();
        let found = if next {
            peaks.into_iter().find(|&p| p + 1 > t)
        } else {
            peaks.into_iter().rev().find(|&p| p + 1 < t)
        };
        match found {
            Some(p) => self.send_all(Command::Seek(p + 1)),
            None if next => {
                self.state.message = Some("no confirmed peak after this step yet".into())
            }
            None => self.state.message = Some("no peak before this step".into()),
        }
    }

    fn go_live(&mut self) {
        if self.following.is_some() {
            self.state.playing = false;
            self.send_all(Command::Live);
        } else {
            self.state.message = Some("not following a recording (funnel tui --follow LOG)".into());
        }
    }

    /// A/B: a second run with the other prior, in lockstep with the first.
    fn toggle_ab(&mut self) {
        if self.following.is_some() {
            self.state.message = Some(
                "A/B opens once the recording is closed: while following, one run explains it"
                    .into(),
            );
        } else if self.state.b.is_some() {
            self.state.b = None;
            self.workers[1] = None;
            self.b_log = None;
        } else {
            let mut b = self.state.a.inputs.clone();
            b.prior = other_prior(&b.prior);
            self.state.b = Some(state::Side::new(b));
            self.restart(1);
            // Lockstep: B catches up with A.
            let t = self.state.t();
            if let Some(w) = &self.workers[1] {
                w.send(Command::Seek(t));
            }
        }
    }

    /// The linear-Gaussian baseline's strip, fitted by the engine the first time.
    fn toggle_baseline(&mut self) {
        self.state.strip = !self.state.strip;
        if self.state.strip && self.state.baseline.is_none() {
            self.state.message =
                Some("fitting the linear-Gaussian baseline (velocity form, K by BIC)...".into());
            worker::fit_baseline(self.demo.clone(), self.tx.clone());
        }
    }

    fn submit(&mut self, kind: PromptKind, text: &str) {
        let result: Result<()> = (|| {
            match kind {
                PromptKind::Time => {
                    let secs: f64 = text
                        .parse()
                        .map_err(|_| anyhow!("'{text}' is not a time in seconds"))?;
                    let t = self.demo.times.partition_point(|&x| x < secs);
                    self.send_all(Command::Seek(t + 1));
                }
                PromptKind::Settings => {
                    let (which, rest) = match text.split_once(':') {
                        Some(("a" | "A", r)) => (vec![0], r),
                        Some(("b" | "B", r)) => (vec![1], r),
                        _ => (
                            (0..if self.state.b.is_some() { 2 } else { 1 }).collect(),
                            text,
                        ),
                    };
                    for side in which {
                        let current = if side == 0 {
                            &self.state.a.inputs
                        } else {
                            &self
                                .state
                                .b
                                .as_ref()
                                .ok_or_else(|| anyhow!("b: A/B mode is off (press b)"))?
                                .inputs
                        };
                        let new = current.with_settings(rest)?;
                        if side == 0 {
                            self.state.a.inputs = new;
                        } else if let Some(b) = self.state.b.as_mut() {
                            b.inputs = new;
                        }
                        self.restart(side);
                    }
                    self.state.unsaved_rerun = true;
                    self.state.playing = false;
                }
                PromptKind::ExportTrace | PromptKind::ExportProgram => {
                    let path = PathBuf::from(text);
                    let format = format_of(&path)?;
                    let what = if kind == PromptKind::ExportTrace {
                        What::Trace
                    } else {
                        What::Program
                    };
                    if let Some(w) = &self.workers[0] {
                        w.send(Command::Export { what, format, path });
                    }
                }
                PromptKind::Filter => {
                    self.state.compare.filter = text.to_string();
                    self.state.compare.selected = 0;
                }
            }
            Ok(())
        })();
        if let Err(e) = result {
            self.state.message = Some(format!("{e:#}"));
        }
    }

    fn open_compare(&mut self) {
        self.state.mode = Mode::Compare;
        self.state.compare.loading = true;
        worker::list_store(self.state.store.clone(), self.tx.clone());
    }

    fn compare_key(&mut self, code: KeyCode, action: Option<Action>) -> bool {
        use keymap::CompareAction as C;
        let cv = &mut self.state.compare;
        let n = cv.visible().len();
        let Some(a) = keymap::compare_action_of(code) else {
            if action == Some(Action::Help) {
                self.state.mode = Mode::Help;
                return true;
            }
            return false;
        };
        match a {
            C::Close => self.state.mode = Mode::Main,
            C::NextSortColumn => cv.sort = (cv.sort + 1) % state::COMPARE_COLUMNS.len(),
            C::ReverseSort => cv.descending = !cv.descending,
            C::Filter => self.state.prompt = Some((PromptKind::Filter, cv.filter.clone())),
            C::Down(k) => cv.selected = (cv.selected + k).min(n.saturating_sub(1)),
            C::Up(k) => cv.selected = cv.selected.saturating_sub(k),
        }
        true
    }

    /// Clicks on a plot go to that step; the wheel steps.
    fn mouse(&mut self, m: ratatui::crossterm::event::MouseEvent) -> bool {
        if !self.state.mouse || self.state.mode != Mode::Main {
            return false;
        }
        match m.kind {
            MouseEventKind::ScrollDown => self.send_all(Command::Forward(1)),
            MouseEventKind::ScrollUp => self.send_all(Command::Back(1)),
            MouseEventKind::Down(MouseButton::Left) => {
                // The plots fill the left 64% of the top 62%, inside a border.
                let (w, h) = terminal::size().unwrap_or((80, 24));
                let left = (w as u32 * 64 / 100) as u16;
                let top = ((h.saturating_sub(2)) as u32 * 62 / 100) as u16;
                if m.column >= 1 && m.column + 1 < left && m.row < top {
                    let len = self.state.steps_total();
                    let x = (m.column - 1) as usize * len / (left - 2).max(1) as usize;
                    self.send_all(Command::Seek(x + 1));
                }
            }
            _ => return false,
        }
        true
    }
}
