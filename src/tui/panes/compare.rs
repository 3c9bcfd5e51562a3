//! The session store as a table: sortable, filterable, and only the visible rows built.

use super::block;
use crate::tui::state::{State, COMPARE_COLUMNS};
use crate::tui::theme::Theme;
use ratatui::layout::{Constraint, Rect};
use ratatui::text::Line;
use ratatui::widgets::{Cell, Paragraph, Row, Table};
use ratatui::Frame;

pub fn render(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let cv = &st.compare;
    let rows = cv.visible();
    let title = format!(
        "sessions in {}: {} of {} runs{}{} (s/S sort by {}{}, / filter, ↑↓ move, q back)",
        st.store.display(),
        rows.len(),
        cv.rows.len(),
        if cv.filter.is_empty() {
            String::new()
        } else {
            format!(" matching '{}'", cv.filter)
        },
        if cv.problems.is_empty() {
            String::new()
        } else {
            format!(", {} unreadable", cv.problems.len())
        },
        COMPARE_COLUMNS[cv.sort],
        if cv.descending { " desc" } else { "" }
    );
    let blk = block(title, theme);
    let inner = blk.inner(area);
    f.render_widget(blk, area);
    if cv.loading {
        f.render_widget(Paragraph::new("reading the store..."), inner);
        return;
    }
    if rows.is_empty() {
        f.render_widget(
            Paragraph::new(Line::styled(
                "no runs (press s in the main view to save this one)",
                theme.dim(),
            )),
            inner,
        );
        return;
    }
    let h = inner.height.saturating_sub(1) as usize;
    let selected = cv.selected.min(rows.len() - 1);
    let first = selected.saturating_sub(h.saturating_sub(1));
    let body: Vec<Row> = rows
        .iter()
        .enumerate()
        .skip(first)
        .take(h)
        .map(|(i, r)| {
            let cells = vec![
                Cell::from(r.id.clone()),
                Cell::from(r.prior.clone()),
                Cell::from(r.particles.to_string()),
                Cell::from(r.seed.to_string()),
                Cell::from(format!("{:.2}", r.n_eff_mean)),
                Cell::from(r.k.to_string()),
                Cell::from(r.f1.map_or("-".into(), |v| format!("{v:.3}"))),
                Cell::from(format!("{:.2}", r.runtime_s)),
                Cell::from(r.tags.clone()),
                Cell::from(r.log.clone()),
            ];
            let row = Row::new(cells);
            if i == selected {
                row.style(theme.highlight())
            } else {
                row
            }
        })
        .collect();
    let widths = [
        Constraint::Length(27),
        Constraint::Length(11),
        Constraint::Length(5),
        Constraint::Length(5),
        Constraint::Length(7),
        Constraint::Length(3),
        Constraint::Length(6),
        Constraint::Length(7),
        Constraint::Length(18),
        Constraint::Min(10),
    ];
    let header = Row::new(COMPARE_COLUMNS.iter().enumerate().map(|(i, c)| {
        Cell::from(if i == cv.sort {
            format!("{c}{}", if cv.descending { "▼" } else { "▲" })
        } else {
            c.to_string()
        })
    }))
    .style(theme.title());
    f.render_widget(Table::new(body, widths).header(header), inner);
}
