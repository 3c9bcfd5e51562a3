//! A LeRobot dataset's episodes read together (`D`): one row per episode, the furthest
//! from the task's program first, with its program, controllers, K, distance and why.

use super::block;
use crate::tui::state::State;
use crate::tui::theme::Theme;
use ratatui::layout::{Constraint, Rect};
use ratatui::text::Line;
use ratatui::widgets::{Cell, Paragraph, Row, Table, Wrap};
use ratatui::Frame;

pub fn render(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let view = &st.dataset;
    let title = format!(
        "dataset: {} episode(s); task program (shared exactly by {} of {}): {} (↑↓ move, Enter open, b beside this one, q back)",
        view.rows.len(),
        view.shared.0,
        view.shared.1,
        if view.task.is_empty() { "-" } else { &view.task },
    );
    let blk = block(title, theme);
    let inner = blk.inner(area);
    f.render_widget(blk, area);
    if let Some(e) = &view.error {
        f.render_widget(
            Paragraph::new(Line::styled(
                format!("the dataset could not be read: {e}"),
                theme.warning(),
            ))
            .wrap(Wrap { trim: true }),
            inner,
        );
        return;
    }
    if view.loading {
        f.render_widget(
            Paragraph::new(
                "explaining every episode (runs in the store are read, not run again)...",
            ),
            inner,
        );
        return;
    }
    if view.rows.is_empty() {
        f.render_widget(
            Paragraph::new(Line::styled("no episodes", theme.dim())),
            inner,
        );
        return;
    }
    let h = inner.height.saturating_sub(1) as usize;
    let selected = view.selected.min(view.rows.len() - 1);
    let first = selected.saturating_sub(h.saturating_sub(1));
    let body: Vec<Row> = view
        .rows
        .iter()
        .enumerate()
        .skip(first)
        .take(h)
        .map(|(i, r)| {
            let why = r.error.clone().unwrap_or_else(|| r.reason.clone());
            let row = Row::new(vec![
                Cell::from(r.episode.to_string()),
                Cell::from(r.controllers.to_string()),
                Cell::from(r.k.to_string()),
                Cell::from(r.distance.to_string()),
                Cell::from(r.program.clone()),
                Cell::from(why),
            ]);
            if i == selected {
                row.style(theme.highlight())
            } else {
                row
            }
        })
        .collect();
    let widths = [
        Constraint::Length(7),
        Constraint::Length(5),
        Constraint::Length(3),
        Constraint::Length(5),
        Constraint::Percentage(40),
        Constraint::Min(20),
    ];
    let header =
        Row::new(["episode", "ctrl", "K", "dist", "program", "reason"]).style(theme.title());
    f.render_widget(Table::new(body, widths).header(header), inner);
}
