//! The induced program, with the instruction running at the current step highlighted;
//! in A/B mode both programs side by side.

use super::block;
use crate::program::cursor;
use crate::tui::state::State;
use crate::tui::theme::Theme;
use crate::tui::view::ShownRun as Snapshot;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;
use ratatui::Frame;

pub fn render(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let sides: Vec<(&str, Option<&Snapshot>)> = std::iter::once(("A", st.a.snap.as_ref()))
        .chain(st.b.as_ref().map(|b| ("B", b.snap.as_ref())))
        .collect();
    let parts = Layout::default()
        .direction(Direction::Horizontal)
        .constraints(vec![Constraint::Ratio(1, sides.len() as u32); sides.len()])
        .split(area);
    for (i, (name, snap)) in sides.into_iter().enumerate() {
        one(
            f,
            parts[i],
            if st.b.is_some() { Some(name) } else { None },
            snap,
            theme,
        );
    }
}

/// Listing lines, the index of the running one, and a note on where the cursor is.
pub fn lines_of(snap: &Snapshot) -> Option<(Vec<String>, Option<usize>, String)> {
    let s = snap.so_far.as_ref()?;
    let sample = snap.t.saturating_sub(1);
    let pos = s.position_at(sample);
    let c = pos.and_then(|p| cursor(&s.program, p));
    let running = c
        .as_ref()
        .and_then(|c| s.listing.iter().position(|l| l.path == c.path));
    let lines = s
        .listing
        .iter()
        .map(|l| format!("{}{}", "    ".repeat(l.depth), l.text))
        .collect();
    let note = match (&c, pos) {
        (Some(c), Some(p)) => {
            let loops = if c.iterations.is_empty() {
                String::new()
            } else {
                format!(
                    ", loop pass {}",
                    c.iterations
                        .iter()
                        .map(|i| (i + 1).to_string())
                        .collect::<Vec<_>>()
                        .join("/")
                )
            };
            format!(
                "symbol {} at trace position {}/{}{loops}",
                c.symbol,
                p + 1,
                s.symbols.trace.len()
            )
        }
        _ => "after the symbols read so far".to_string(),
    };
    Some((lines, running, note))
}

fn one(f: &mut Frame, area: Rect, name: Option<&str>, snap: Option<&Snapshot>, theme: &Theme) {
    let prefix = name.map_or(String::new(), |n| format!("{n} "));
    let Some((lines, running, note)) = snap.and_then(lines_of) else {
        f.render_widget(block(format!("{prefix}program: none yet"), theme), area);
        return;
    };
    let s = snap
        .and_then(|s| s.so_far.as_ref())
        .expect("lines_of found it");
    let title = if s.is_final {
        format!("{prefix}program ({note})")
    } else {
        format!("{prefix}program so far, samples < {} ({note})", s.upto)
    };
    let blk = block(title, theme);
    let inner = blk.inner(area);
    f.render_widget(blk, area);
    // Keep the running line in view.
    let h = inner.height as usize;
    let first = running
        .map_or(0, |r| r.saturating_sub(h / 2))
        .min(lines.len().saturating_sub(h));
    let shown: Vec<Line> = lines
        .iter()
        .enumerate()
        .skip(first)
        .take(h)
        .map(|(i, l)| {
            if Some(i) == running {
                Line::from(Span::styled(format!("▶ {l}"), theme.highlight()))
            } else {
                Line::raw(format!("  {l}"))
            }
        })
        .collect();
    f.render_widget(Paragraph::new(shown), inner);
}
