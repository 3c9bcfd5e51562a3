//! The workbench's terminal: raw mode and the alternate screen for its lifetime (put back
//! on every exit, a panic included), the one loading screen, the input thread, and the
//! loop that hands events to the [`App`] and draws it.

use super::app::{App, Opening, Options};
use super::graphics;
use super::panes;
use super::theme::Theme;
use super::worker::Msg;
use crate::pipeline::LoadedLog;
use anyhow::{anyhow, Context, Result};
use ratatui::backend::{Backend, CrosstermBackend};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};
use ratatui::crossterm::{execute, terminal};
use ratatui::Terminal;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Frames while playing: at most this often.
const FRAME: Duration = Duration::from_millis(33);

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
        Opening::Loaded(log) => {
            App::with_grounding(log, opts.inputs, opts.store, opts.mouse, opts.grounding, tx)
        }
        Opening::Read { path, options } => {
            match read_on_screen(&mut term, &rx, &path, options.clone())? {
                Some(log) => App::with_grounding(
                    log,
                    opts.inputs,
                    opts.store,
                    opts.mouse,
                    opts.grounding,
                    tx,
                )
                .with_source(path, options),
                None => return Ok(()),
            }
        }
        Opening::Follow {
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

/// Quitting keys on a loading screen: q, Esc or Ctrl-C.
fn quits(k: &ratatui::crossterm::event::KeyEvent) -> bool {
    k.kind != KeyEventKind::Release
        && (matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
            || (k.code == KeyCode::Char('c') && k.modifiers.contains(event::KeyModifiers::CONTROL)))
}

/// The one loading screen: `step` looks for the log (and says how far it has got in
/// the frame it draws) until it has one; `None` if the user quits first.
fn loading_screen<B: Backend + std::io::Write>(
    term: &mut Terminal<B>,
    rx: &Receiver<Msg>,
    mut step: impl FnMut() -> Result<Option<LoadedLog>>,
    mut render: impl FnMut(&mut ratatui::Frame),
) -> Result<Option<LoadedLog>> {
    loop {
        if let Some(log) = step()? {
            return Ok(Some(log));
        }
        execute!(term.backend_mut(), terminal::BeginSynchronizedUpdate)?;
        term.draw(&mut render)
            .map_err(|e| anyhow!("drawing: {e}"))?;
        execute!(term.backend_mut(), terminal::EndSynchronizedUpdate)?;
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(Msg::Key(k)) if quits(&k) => return Ok(None),
            Ok(Msg::Resize) => {
                let _ = term.autoresize();
            }
            _ => {}
        }
    }
}

/// Read the log on a thread while the screen shows how far it has got.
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
    loading_screen(
        term,
        rx,
        || result_rx.try_recv().ok().transpose(),
        |f| {
            let (done, total) = (done.load(Ordering::Relaxed), total.load(Ordering::Relaxed));
            panes::render_loading(f, path, done, total, started.elapsed())
        },
    )
}

/// Wait, with the screen saying so, until a recording holds a demonstration that loads:
/// its whole records so far, for the workbench to open on.
fn wait_for_recording<B: Backend + std::io::Write>(
    term: &mut Terminal<B>,
    rx: &Receiver<Msg>,
    path: &std::path::Path,
    options: &crate::log::LoadOptions,
) -> Result<Option<LoadedLog>> {
    let log = std::cell::RefCell::new(crate::log::growing::GrowingLog::new(path));
    let status = std::cell::RefCell::new("waiting for the recorder to create the file".to_string());
    let started = Instant::now();
    loading_screen(
        term,
        rx,
        || {
            let mut log = log.borrow_mut();
            if log.poll()? != crate::log::growing::Change::Quiet {
                if let Some(data) = log.data()? {
                    match LoadedLog::growing(path, data, options, None) {
                        Ok(loaded) if loaded.demo.len() >= 4 => return Ok(Some(loaded)),
                        Ok(loaded) => {
                            *status.borrow_mut() =
                                format!("{} joint samples so far", loaded.demo.len())
                        }
                        Err(e) => *status.borrow_mut() = format!("{e:#}"),
                    }
                }
            }
            Ok(None)
        },
        |f| {
            panes::render_waiting(
                f,
                path,
                log.borrow().complete_bytes(),
                &status.borrow(),
                started.elapsed(),
            )
        },
    )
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
