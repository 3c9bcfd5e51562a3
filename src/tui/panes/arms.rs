//! Two arms on one time axis (`A`): each arm explained on its own by the engine, as
//! `funnel run` explains it; a lane per arm coloured by its symbols (waits dotted, an
//! idle arm held), the cursor at the step in view, what each arm does there, and each
//! arm's program on one line.

use super::block;
use crate::pipeline::arms::{ArmRun, StepKind, TwoArms};
use crate::tui::plot::Plot;
use crate::tui::state::State;
use crate::tui::theme::Theme;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::text::Line;
use ratatui::widgets::Paragraph;
use ratatui::Frame;

/// The strip's colours, so a symbol has the same colour here as there.
const COLOURS: [u8; 10] = [39, 208, 118, 196, 141, 220, 51, 205, 250, 130];

pub fn render(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let title = "two arms, each explained on its own (A: back to the program)";
    let both = match &st.arms {
        None => {
            f.render_widget(
                Paragraph::new("explaining each arm on its own...").block(block(title, theme)),
                area,
            );
            return;
        }
        Some(Err(e)) => {
            f.render_widget(
                Paragraph::new(format!("the arms could not be explained apart: {e}"))
                    .block(block(title, theme)),
                area,
            );
            return;
        }
        Some(Ok(both)) => both,
    };
    f.render_widget(block(title, theme), area);
    let inner = Rect {
        x: area.x + 1,
        y: area.y + 1,
        width: area.width.saturating_sub(2),
        height: area.height.saturating_sub(2),
    };
    let Some(a) = st.a.snap.as_ref() else { return };
    let now_s = a.times.get(a.t.saturating_sub(1)).copied().unwrap_or(0.0);
    let end_s = a
        .times
        .last()
        .copied()
        .unwrap_or(0.0)
        .max(f64::MIN_POSITIVE);
    let mut y = inner.y;
    let bottom = inner.y + inner.height;
    for arm in &both.arms {
        if y + 3 > bottom {
            break;
        }
        let header = Line::from(header_of(arm)).style(theme.title());
        f.render_widget(
            Paragraph::new(header),
            Rect {
                y,
                height: 1,
                ..inner
            },
        );
        lane(
            f,
            Rect {
                y: y + 1,
                height: 1,
                ..inner
            },
            both,
            arm,
            end_s,
            theme,
        );
        let cursor = Plot::column_of(a.t.saturating_sub(1), a.len, inner.width);
        f.buffer_mut()[(inner.x + cursor, y + 1)].set_style(theme.cursor());
        let doing = Line::from(format!("  at {now_s:.1} s: {}", doing_at(both, arm, now_s)));
        f.render_widget(
            Paragraph::new(doing),
            Rect {
                y: y + 2,
                height: 1,
                ..inner
            },
        );
        y += 3;
    }
}

/// The arm, and its controllers, symbols and program, or why it is held.
fn header_of(arm: &ArmRun) -> String {
    let side = arm.side.name();
    match &arm.record {
        Some(r) => format!(
            "{side} arm: {} controllers, K = {}: {}",
            r.summary.controllers,
            r.summary.k,
            crate::pipeline::dataset::one_line(&r.program)
        ),
        None => format!(
            "{side} arm: idle, held throughout ({})",
            arm.idle_why.as_deref().unwrap_or("it does not move")
        ),
    }
}

/// One arm's steps over the log's time, a column a slice of it: controllers in their
/// symbol's colour (its digit without colour), waits dotted, a hold dashed.
fn lane(f: &mut Frame, area: Rect, both: &TwoArms, arm: &ArmRun, end_s: f64, theme: &Theme) {
    let buf = f.buffer_mut();
    for c in 0..area.width {
        let t = (c as f64 + 0.5) / area.width.max(1) as f64 * end_s;
        let mine = both
            .timeline
            .iter()
            .filter(|s| s.side == arm.side && s.start_s <= t && t < s.end_s.max(s.start_s));
        // A wait lies over the controller it waits in: it is what the arm does then.
        let step = mine
            .clone()
            .find(|s| matches!(s.what, StepKind::Wait { .. }))
            .or_else(|| mine.clone().next());
        let cell = &mut buf[(area.x + c, area.y)];
        match step.map(|s| &s.what) {
            Some(StepKind::Controller { symbol }) => {
                if theme.has_color() {
                    cell.set_char('█').set_style(
                        Style::default().fg(Color::Indexed(COLOURS[symbol % COLOURS.len()])),
                    );
                } else {
                    cell.set_char(char::from_digit((*symbol % 36) as u32, 36).unwrap_or('?'));
                }
            }
            Some(StepKind::Wait { .. }) => {
                cell.set_char('·').set_style(theme.dim());
            }
            Some(StepKind::Hold) => {
                cell.set_char('─').set_style(theme.dim());
            }
            None => {}
        }
    }
}

/// What the arm does at `t` seconds: its controller's symbol and span, and a wait.
fn doing_at(both: &TwoArms, arm: &ArmRun, t: f64) -> String {
    let mut parts = Vec::new();
    for s in both
        .timeline
        .iter()
        .filter(|s| s.side == arm.side && s.start_s <= t && t <= s.end_s)
    {
        parts.push(match &s.what {
            StepKind::Controller { symbol } => {
                format!("S{symbol} ({:.1}-{:.1} s)", s.start_s, s.end_s)
            }
            StepKind::Wait { for_arm } => format!(
                "waits for the {} arm ({:.1}-{:.1} s)",
                for_arm.name(),
                s.start_s,
                s.end_s
            ),
            StepKind::Hold => "held".into(),
        });
    }
    if parts.is_empty() {
        "-".into()
    } else {
        parts.join(", ")
    }
}
