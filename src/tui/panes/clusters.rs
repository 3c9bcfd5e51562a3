//! The controller clusters as a table (id, count, gain, goal), with the curve K was
//! chosen on; in A/B mode one table per run.

use super::block;
use crate::tui::plot::{range_of, Plot, Series};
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
        .direction(Direction::Vertical)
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

fn one(f: &mut Frame, area: Rect, name: Option<&str>, snap: Option<&Snapshot>, theme: &Theme) {
    let so_far = snap.and_then(|s| s.so_far.as_ref());
    let title = match (so_far, name) {
        (Some(s), n) => format!(
            "{}clusters: K = {} of {} controllers{}",
            n.map_or(String::new(), |n| format!("{n} ")),
            s.symbols.clustering.k,
            s.symbols.controllers.len(),
            if s.is_final {
                String::new()
            } else {
                format!(" (so far: samples < {})", s.upto)
            }
        ),
        (None, n) => format!(
            "{}clusters: none confirmed yet",
            n.map_or(String::new(), |n| format!("{n} "))
        ),
    };
    let blk = block(title, theme);
    let inner = blk.inner(area);
    f.render_widget(blk, area);
    let Some(s) = so_far else { return };
    let sy = &s.symbols;
    // The curve K is chosen on: K-means inertia, or the grouping's BIC.
    let curve: Vec<f64> = match &sy.segmentation {
        Some(seg) => seg.bic.iter().map(|b| b.unwrap_or(f64::NAN)).collect(),
        None => sy.clustering.inertia.clone(),
    };
    let (table_area, curve_area) =
        if inner.width > 50 && curve.iter().filter(|v| v.is_finite()).count() > 1 {
            let c = Layout::default()
                .direction(Direction::Horizontal)
                .constraints([Constraint::Min(30), Constraint::Length(18)])
                .split(inner);
            (c[0], Some(c[1]))
        } else {
            (inner, None)
        };
    let mut lines = vec![Line::styled(
        format!("{:>3} {:>5} {:>7}  goal", "id", "count", "gain"),
        theme.dim(),
    )];
    for (c, centroid) in sy.clustering.centroids.iter().enumerate() {
        let count = sy.peak_labels.iter().filter(|&&l| l == c).count();
        let goal = centroid
            .goal
            .iter()
            .map(|g| format!("{g:+.2}"))
            .collect::<Vec<_>>()
            .join(" ");
        lines.push(Line::from(vec![
            Span::raw(format!("{c:>3} {count:>5} {:>7.3}  ", centroid.gain)),
            Span::styled(goal, theme.goal()),
        ]));
    }
    let rows = lines.len() as u16;
    f.render_widget(Paragraph::new(lines), table_area);
    // What the reading found about the motion, under the table when there is room.
    if let Some(note) = sy.remarks.iter().find(|r| r.starts_with("motion:")) {
        if table_area.height > rows + 1 {
            let below = Rect {
                y: table_area.y + rows + 1,
                height: table_area.height - rows - 1,
                ..table_area
            };
            f.render_widget(
                Paragraph::new(Line::styled(note.clone(), theme.dim()))
                    .wrap(ratatui::widgets::Wrap { trim: true }),
                below,
            );
        }
    }
    if let Some(ca) = curve_area {
        let label = if sy.segmentation.is_some() {
            "BIC by K"
        } else {
            "inertia by K"
        };
        f.render_widget(
            Paragraph::new(Line::styled(
                format!("{label} (K={})", sy.clustering.k),
                theme.dim(),
            )),
            Rect { height: 1, ..ca },
        );
        let plot_area = Rect {
            y: ca.y + 1,
            height: ca.height.saturating_sub(1),
            ..ca
        };
        let shown = &curve[..curve.len().min(20)];
        Plot {
            y_range: range_of([shown]),
            series: vec![Series {
                values: shown,
                style: theme.series_a(),
            }],
            x_len: shown.len(),
            cursor: Some((
                sy.clustering
                    .k
                    .saturating_sub(1)
                    .min(shown.len().saturating_sub(1)),
                theme.cursor(),
            )),
            marks: vec![],
            hline: None,
        }
        .render(plot_area, f.buffer_mut());
    }
}
