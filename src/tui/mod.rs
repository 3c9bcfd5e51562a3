//! The workbench: step through inference on a log in the terminal, one run or two side
//! by side. The engine runs on worker threads ([`worker`]); this thread owns the
//! [`state::State`], turns keys into commands, and redraws from the latest snapshots
//! only when something changed, at most ~30 times a second.

pub mod graphics;
pub mod keymap;
pub mod panes;
pub mod plot;
pub mod state;
pub mod theme;
pub mod view;
pub mod worker;

use crate::log::Demo;
use crate::pipeline::{Job, LoadedLog, PriorSpec, RunInputs};
use crate::session::export::{Format, What};
use anyhow::{anyhow, bail, Context, Result};
use keymap::Action;
use ratatui::backend::{Backend, CrosstermBackend};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, MouseButton, MouseEventKind};
use ratatui::crossterm::{execute, terminal};
use ratatui::Terminal;
use state::{CompareRow, Mode, PromptKind, State, SPEEDS};
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::time::{Duration, Instant};
use theme::{ColorMode, Theme};
use worker::{Command, Msg, Worker};

/// How the workbench starts.
pub struct Options {
    /// The log (its hash is what saved runs record): read already, or to be read with
    /// the workbench on screen.
    pub log: LogSource,
    pub inputs: RunInputs,
    pub store: PathBuf,
    pub color: ColorMode,
    pub mouse: bool,
    pub images: graphics::ImageMode,
    /// Grounding networks whose goals are drawn on the camera image.
    pub grounding: Option<PathBuf>,
}

/// Where the workbench's log comes from.
pub enum LogSource {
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

/// Frames while playing: at most this often.
const FRAME: Duration = Duration::from_millis(33);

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
}

/// Parse `prior=P seed=S N=K segmenter=X KEY=VALUE ...` onto a run's inputs.
pub fn apply_settings(inputs: &RunInputs, text: &str) -> Result<RunInputs> {
    let (mut prior, mut seed) = (inputs.prior.clone(), inputs.seed);
    let mut overrides = Vec::new();
    for item in text.split_whitespace() {
        let (k, v) = item
            .split_once('=')
            .ok_or_else(|| anyhow!("'{item}' is not KEY=VALUE"))?;
        match k {
            "prior" => {
                prior = match PriorSpec::parse(v)? {
                    PriorSpec::Attribution { .. } => match &inputs.prior {
                        a @ PriorSpec::Attribution { .. } => a.clone(),
                        _ => PriorSpec::parse("attribution")?,
                    },
                    b => b,
                }
            }
            "seed" => {
                seed = v
                    .parse()
                    .map_err(|_| anyhow!("seed: '{v}' is not a whole number"))?
            }
            "N" | "n" | "particles" => overrides.push(format!("particles={v}")),
            "segmenter" => overrides.push(format!("segments.segmenter=\"{v}\"")),
            _ => overrides.push(item.to_string()),
        }
    }
    let config = inputs.config.with_overrides(&overrides)?;
    Ok(RunInputs::new(prior, config, seed, inputs.tolerance)?
        .with_memory_limit(inputs.memory_limit)
        .with_saliency_cache(inputs.saliency_cache.clone()))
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
            crate::grounding::execute::LoggedExecution::of(&demo).map(|e| e.summary());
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
        self.workers[side] = Some(worker::spawn(
            side,
            self.generation,
            Job::new(self.log.clone(), inputs).with_tags(vec!["workbench".into()]),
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
        if let Some((kind, text)) = self.state.prompt.as_mut() {
            match k.code {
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
            Mode::Main => {}
        }
        let Some(action) = action else { return false };
        if action != Action::Quit {
            self.state.quit_armed = false;
        }
        match action {
            Action::Quit => {
                if self.state.unsaved_rerun && !self.state.quit_armed {
                    self.state.quit_armed = true;
                    self.state.message = Some(
                        "a rerun is not saved: s saves it, q again quits without saving".into(),
                    );
                } else {
                    self.quit = true;
                }
            }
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
            Action::Faster | Action::Slower => {
                let i = SPEEDS
                    .iter()
                    .position(|&s| s >= self.state.speed)
                    .unwrap_or(SPEEDS.len() - 1);
                let j = if action == Action::Faster {
                    (i + 1).min(SPEEDS.len() - 1)
                } else {
                    i.saturating_sub(1)
                };
                self.state.speed = SPEEDS[j];
            }
            Action::Start => self.send_all(Command::Seek(0)),
            Action::End => self.send_all(Command::Seek(usize::MAX)),
            Action::NextPeak => {
                let t = self.state.t();
                match self.peaks().into_iter().find(|&p| p + 1 > t) {
                    Some(p) => self.send_all(Command::Seek(p + 1)),
                    None => {
                        self.state.message = Some("no confirmed peak after this step yet".into())
                    }
                }
            }
            Action::PrevPeak => {
                let t = self.state.t();
                match self.peaks().into_iter().rev().find(|&p| p + 1 < t) {
                    Some(p) => self.send_all(Command::Seek(p + 1)),
                    None => self.state.message = Some("no peak before this step".into()),
                }
            }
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
            Action::Live => {
                if self.following.is_some() {
                    self.state.playing = false;
                    self.send_all(Command::Live);
                } else {
                    self.state.message =
                        Some("not following a recording (funnel tui --follow LOG)".into());
                }
            }
            Action::ToggleAb if self.following.is_some() => {
                self.state.message = Some(
                    "A/B opens once the recording is closed: while following, one run explains it"
                        .into(),
                );
            }
            Action::ToggleAb => {
                if self.state.b.is_some() {
                    self.state.b = None;
                    self.workers[1] = None;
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
            Action::Save => {
                self.state.message = Some("saving...".into());
                if let Some(w) = &self.workers[0] {
                    w.send(Command::Save);
                }
            }
            Action::Compare => self.open_compare(),
            Action::ToggleBaseline => {
                self.state.strip = !self.state.strip;
                if self.state.strip && self.state.baseline.is_none() {
                    self.state.message = Some(
                        "fitting the linear-Gaussian baseline (velocity form, K by BIC)...".into(),
                    );
                    let (tx, demo) = (self.tx.clone(), self.demo.clone());
                    std::thread::spawn(move || {
                        let r = crate::baselines::lgs::fit(
                            &demo,
                            crate::baselines::lgs::Form::Velocity,
                            20,
                        )
                        .map(|f| {
                            (
                                format!("LGS K={}", f.k),
                                crate::baselines::timeline::segments_of(&f.labels, f.first),
                            )
                        })
                        .map_err(|e| format!("{e:#}"));
                        let _ = tx.send(Msg::Baseline(r));
                    });
                }
            }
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
        true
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
                        let new = apply_settings(current, rest)?;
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
        let (tx, store) = (self.tx.clone(), self.state.store.clone());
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

/// Put the terminal back: raw mode off, main screen, mouse released, cursor shown.
fn restore_terminal() {
    let _ = terminal::disable_raw_mode();
    let _ = execute!(
        std::io::stdout(),
        event::DisableMouseCapture,
        terminal::EndSynchronizedUpdate,
        terminal::LeaveAlternateScreen,
        ratatui::crossterm::cursor::Show
    );
}

struct TerminalGuard;

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        restore_terminal();
    }
}

/// Open the workbench; returns when the user quits.
pub fn run(opts: Options) -> Result<()> {
    let theme = Theme::new(opts.color);
    // A panic anywhere restores the terminal before the message is printed.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        restore_terminal();
        hook(info);
    }));
    terminal::enable_raw_mode().context("cannot put the terminal in raw mode")?;
    let _guard = TerminalGuard;
    let mut stdout = std::io::stdout();
    execute!(
        stdout,
        terminal::EnterAlternateScreen,
        ratatui::crossterm::cursor::Hide
    )
    .context("cannot open the alternate screen")?;
    if opts.mouse {
        execute!(stdout, event::EnableMouseCapture)?;
    }
    // Before anything reads the terminal's input: the image protocol query reads replies.
    let graphics = if theme.has_color() {
        graphics::Graphics::query(opts.images)
    } else {
        None
    };
    let mut term = Terminal::new(CrosstermBackend::new(stdout))?;
    let (tx, rx) = std::sync::mpsc::channel();
    spawn_input(tx.clone());
    let mut app = match opts.log {
        LogSource::Loaded(log) => {
            App::with_grounding(log, opts.inputs, opts.store, opts.mouse, opts.grounding, tx)
        }
        LogSource::Read { path, options } => {
            match read_on_screen(&mut term, &rx, &path, options)? {
                Some(log) => App::with_grounding(
                    log,
                    opts.inputs,
                    opts.store,
                    opts.mouse,
                    opts.grounding,
                    tx,
                ),
                None => return Ok(()),
            }
        }
        LogSource::Follow {
            path,
            options,
            quiet,
        } => match wait_for_recording(&mut term, &rx, &path, &options)? {
            Some(log) => App::following(
                log,
                path,
                options,
                quiet,
                opts.inputs,
                opts.store,
                opts.mouse,
                opts.grounding,
                tx,
            ),
            None => return Ok(()),
        },
    };
    app.state.graphics = graphics;
    event_loop(&mut app, &mut term, &rx, &theme)
}

/// Read the log on a thread while the screen shows how far it has got; `None` if the
/// user quits first (q, Esc or Ctrl-C).
fn read_on_screen<B: Backend + std::io::Write>(
    term: &mut Terminal<B>,
    rx: &Receiver<Msg>,
    path: &std::path::Path,
    mut options: crate::log::LoadOptions,
) -> Result<Option<LoadedLog>> {
    use std::sync::atomic::{AtomicU64, Ordering};
    let done = Arc::new(AtomicU64::new(0));
    let total = Arc::new(AtomicU64::new(
        std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
    ));
    let (d, t) = (done.clone(), total.clone());
    options.progress = crate::log::mcap_scan::Progress(Some(Arc::new(move |done, total| {
        d.store(done, Ordering::Relaxed);
        t.store(total, Ordering::Relaxed);
    })));
    let (result_tx, result_rx) = std::sync::mpsc::channel();
    let owned = path.to_path_buf();
    std::thread::spawn(move || {
        let _ = result_tx.send(LoadedLog::read(&owned, &options));
    });
    let started = Instant::now();
    loop {
        if let Ok(read) = result_rx.try_recv() {
            return read.map(Some);
        }
        let (done, total) = (done.load(Ordering::Relaxed), total.load(Ordering::Relaxed));
        execute!(term.backend_mut(), terminal::BeginSynchronizedUpdate)?;
        term.draw(|f| panes::render_loading(f, path, done, total, started.elapsed()))
            .map_err(|e| anyhow!("drawing: {e}"))?;
        execute!(term.backend_mut(), terminal::EndSynchronizedUpdate)?;
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(Msg::Key(k))
                if k.kind != KeyEventKind::Release
                    && (matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
                        || (k.code == KeyCode::Char('c')
                            && k.modifiers.contains(event::KeyModifiers::CONTROL))) =>
            {
                return Ok(None)
            }
            Ok(Msg::Resize) => {
                let _ = term.autoresize();
            }
            _ => {}
        }
    }
}

/// Wait, with the screen saying so, until a recording holds a demonstration that loads:
/// its whole records so far, for the workbench to open on. `None` if the user quits.
fn wait_for_recording<B: Backend + std::io::Write>(
    term: &mut Terminal<B>,
    rx: &Receiver<Msg>,
    path: &std::path::Path,
    options: &crate::log::LoadOptions,
) -> Result<Option<LoadedLog>> {
    let mut log = crate::log::follow::GrowingLog::new(path);
    let started = Instant::now();
    let mut status = "waiting for the recorder to create the file".to_string();
    loop {
        if log.poll()? != crate::log::follow::Change::Quiet {
            if let Some(data) = log.data()? {
                match LoadedLog::growing(path, data, options, None) {
                    Ok(log) if log.demo.len() >= 4 => return Ok(Some(log)),
                    Ok(log) => status = format!("{} joint samples so far", log.demo.len()),
                    Err(e) => status = format!("{e:#}"),
                }
            }
        }
        execute!(term.backend_mut(), terminal::BeginSynchronizedUpdate)?;
        term.draw(|f| {
            panes::render_waiting(f, path, log.complete_bytes(), &status, started.elapsed())
        })
        .map_err(|e| anyhow!("drawing: {e}"))?;
        execute!(term.backend_mut(), terminal::EndSynchronizedUpdate)?;
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(Msg::Key(k))
                if k.kind != KeyEventKind::Release
                    && (matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
                        || (k.code == KeyCode::Char('c')
                            && k.modifiers.contains(event::KeyModifiers::CONTROL))) =>
            {
                return Ok(None)
            }
            Ok(Msg::Resize) => {
                let _ = term.autoresize();
            }
            _ => {}
        }
    }
}

fn spawn_input(tx: Sender<Msg>) {
    std::thread::spawn(move || loop {
        let msg = match event::read() {
            Ok(Event::Key(k)) => Msg::Key(k),
            Ok(Event::Mouse(m)) => Msg::Mouse(m),
            Ok(Event::Resize(..)) => Msg::Resize,
            Ok(_) => continue,
            Err(_) => return,
        };
        if tx.send(msg).is_err() {
            return;
        }
    });
}

/// Draw one frame inside a synchronized update, so the terminal shows it whole.
pub fn draw<B: Backend + std::io::Write>(
    term: &mut Terminal<B>,
    app: &App,
    theme: &Theme,
) -> Result<()> {
    execute!(term.backend_mut(), terminal::BeginSynchronizedUpdate)?;
    term.draw(|f| panes::render(f, &app.state, theme))
        .map_err(|e| anyhow!("drawing: {e}"))?;
    execute!(term.backend_mut(), terminal::EndSynchronizedUpdate)?;
    Ok(())
}

fn event_loop<B: Backend + std::io::Write>(
    app: &mut App,
    term: &mut Terminal<B>,
    rx: &Receiver<Msg>,
    theme: &Theme,
) -> Result<()> {
    let mut mouse_on = app.state.mouse;
    draw(term, app, theme)?;
    let mut last_tick = Instant::now();
    let mut last_draw = Instant::now();
    let mut dirty = false;
    while !app.quit {
        // Idle: block until something happens. Playing: wake every frame to step.
        let msg = if app.state.playing || dirty {
            match rx.recv_timeout(FRAME.saturating_sub(last_draw.elapsed())) {
                Ok(m) => Some(m),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
        } else {
            match rx.recv() {
                Ok(m) => Some(m),
                Err(_) => return Ok(()),
            }
        };
        if let Some(m) = msg {
            dirty |= app.handle(m);
            while let Ok(m) = rx.try_recv() {
                dirty |= app.handle(m);
            }
        }
        if app.state.mouse != mouse_on {
            mouse_on = app.state.mouse;
            if mouse_on {
                execute!(term.backend_mut(), event::EnableMouseCapture)?;
            } else {
                execute!(term.backend_mut(), event::DisableMouseCapture)?;
            }
        }
        app.tick(last_tick.elapsed());
        last_tick = Instant::now();
        if dirty && last_draw.elapsed() >= FRAME {
            draw(term, app, theme)?;
            last_draw = Instant::now();
            dirty = false;
        }
    }
    Ok(())
}
