//! One file per pane; each renders the state's snapshots and nothing else.

pub mod arms;
pub mod camera;
pub mod clusters;
pub mod compare;
pub mod dataset;
pub mod help;
pub mod joints;
pub mod neff;
pub mod program;
pub mod status;
pub mod strip;

use super::state::{Mode, State};
use super::theme::Theme;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Wrap};
use ratatui::Frame;

/// The smallest terminal the workbench draws in.
pub const MIN_SIZE: (u16, u16) = (80, 24);

/// A bordered block with a title.
pub fn block<'a>(title: impl Into<Line<'a>>, theme: &Theme) -> Block<'a> {
    Block::default()
        .borders(Borders::ALL)
        .title(title.into().style(theme.title()))
}

/// The screen while the log is read: which log, how far, and how to leave.
/// The screen while a recording to follow has no demonstration yet.
pub fn render_waiting(
    f: &mut Frame,
    path: &std::path::Path,
    bytes: u64,
    status: &str,
    elapsed: std::time::Duration,
) {
    use crate::pipeline::memory::human_bytes;
    let area = f.area();
    let width = area.width.saturating_sub(4).min(96);
    let lines = vec![
        Line::from(format!("Funnel: following {}", path.display())),
        Line::from(""),
        Line::from(format!(
            "waiting for the recording · {} of whole records · {:.1} s",
            human_bytes(bytes),
            elapsed.as_secs_f64()
        )),
        Line::from(status.to_string()),
        Line::from(""),
        Line::from("q quits"),
    ];
    let h = lines.len() as u16 + 2;
    let r = Rect {
        x: area.x + area.width.saturating_sub(width) / 2,
        y: area.y + area.height.saturating_sub(h) / 2,
        width: width.min(area.width),
        height: h.min(area.height),
    };
    f.render_widget(
        Paragraph::new(lines)
            .wrap(ratatui::widgets::Wrap { trim: true })
            .block(Block::bordered()),
        r,
    );
}

pub fn render_loading(
    f: &mut Frame,
    path: &std::path::Path,
    done: u64,
    total: u64,
    elapsed: std::time::Duration,
) {
    use crate::pipeline::memory::human_bytes;
    let area = f.area();
    let width = area.width.saturating_sub(4).min(72);
    // Inside the borders and the brackets.
    let inner = width.saturating_sub(4) as usize;
    let filled = if total > 0 {
        (done.min(total) as f64 / total as f64 * inner as f64) as usize
    } else {
        0
    };
    let bar = format!(
        "[{}{}]",
        "#".repeat(filled),
        ".".repeat(inner.saturating_sub(filled))
    );
    let lines = vec![
        Line::from(format!("Funnel: reading {}", path.display())),
        Line::from(""),
        Line::from(bar),
        Line::from(format!(
            "{} of {} · {:.1} s",
            human_bytes(done),
            human_bytes(total),
            elapsed.as_secs_f64()
        )),
        Line::from(""),
        Line::from("q quits"),
    ];
    let h = lines.len() as u16 + 2;
    let r = Rect {
        x: area.x + area.width.saturating_sub(width) / 2,
        y: area.y + area.height.saturating_sub(h) / 2,
        width: width.min(area.width),
        height: h.min(area.height),
    };
    f.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL)),
        r,
    );
}

/// The whole screen.
pub fn render(f: &mut Frame, st: &State, theme: &Theme) {
    let area = f.area();
    if area.width < MIN_SIZE.0 || area.height < MIN_SIZE.1 {
        let text = format!(
            "The terminal is {}x{}; the workbench needs at least {}x{}. Enlarge it, or press q to quit.",
            area.width, area.height, MIN_SIZE.0, MIN_SIZE.1
        );
        f.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }), area);
        return;
    }
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Min(10),
            Constraint::Length(1),
            Constraint::Length(1),
        ])
        .split(area);
    match st.mode {
        Mode::Compare => compare::render(f, rows[0], st, theme),
        Mode::Dataset => dataset::render(f, rows[0], st, theme),
        _ => main_view(f, rows[0], st, theme),
    }
    status::render(f, rows[1], st, theme);
    status::render_message(f, rows[2], st, theme);
    if st.mode == Mode::Help {
        let w = area.width.min(100);
        let h = area.height.saturating_sub(4).min(help::height());
        let r = Rect::new(area.x + (area.width - w) / 2, area.y + 2, w, h);
        f.render_widget(Clear, r);
        help::render(f, r, theme);
    }
}

fn main_view(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Percentage(62), Constraint::Percentage(38)])
        .split(area);
    // A log without camera frames gives the camera's third to the plots.
    let frames = st.a.snap.as_ref().is_none_or(|a| a.frames > 0);
    let camera_share = if frames { 36 } else { 0 };
    let top = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([
            Constraint::Percentage(100 - camera_share),
            Constraint::Percentage(camera_share),
        ])
        .split(rows[0]);
    let plots = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
        .split(top[0]);
    if st.strip {
        // Two rows under the N_eff plot, inside its frame's width.
        let r = plots[0];
        // Columns line up with the N_eff plot's inside.
        let strip = Rect {
            x: r.x + 1,
            y: r.y + r.height.saturating_sub(2),
            width: r.width.saturating_sub(2),
            height: 2,
        };
        neff::render(
            f,
            Rect {
                height: r.height.saturating_sub(2),
                ..r
            },
            st,
            theme,
        );
        strip::render(f, strip, st, theme);
    } else {
        neff::render(f, plots[0], st, theme);
    }
    joints::render(f, plots[1], st, theme);
    if frames {
        camera::render(f, top[1], st, theme);
    }
    let bottom = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
        .split(rows[1]);
    clusters::render(f, bottom[0], st, theme);
    if st.arms_shown {
        arms::render(f, bottom[1], st, theme);
    } else {
        program::render(f, bottom[1], st, theme);
    }
}
