//! N_eff over the whole log: the steps run so far, the cursor, the candidate-switch
//! threshold, the controllers' peaks and where the arm held at a goal (by the rests and
//! visits readings), and which reading explains the motion; in A/B mode both runs
//! overlaid.

use super::block;
use crate::tui::plot::{Marker, Plot, Series};
use crate::tui::state::State;
use crate::tui::theme::Theme;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::Frame;

pub fn render(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let Some(a) = st.a.snap.as_ref() else {
        f.render_widget(block("N_eff", theme), area);
        return;
    };
    let b = st.b.as_ref().and_then(|s| s.snap.as_ref());
    let at =
        |s: &crate::tui::view::ShownRun| s.n_eff.last().map_or("-".into(), |v| format!("{v:.1}"));
    let mut title = vec![
        Span::raw(format!("N_eff (N = {}) ", a.particles)),
        Span::styled(format!("A {}", at(a)), theme.series_a()),
    ];
    if let Some(b) = b {
        title.push(Span::raw(" "));
        title.push(Span::styled(format!("B {}", at(b)), theme.series_b()));
    }
    if let Some(s) = a.so_far.as_ref() {
        title.push(Span::styled(
            format!(
                " · reading: {} ({} controllers{})",
                s.symbols.reading.name(),
                s.symbols.trace.len(),
                if s.symbols.holds.is_empty() {
                    String::new()
                } else {
                    ", holds ▁".to_string()
                }
            ),
            theme.dim(),
        ));
    }
    let blk = block(Line::from(title), theme);
    let inner = blk.inner(area);
    f.render_widget(blk, area);
    let mut series = vec![Series {
        values: &a.n_eff,
        style: theme.series_a(),
    }];
    if let Some(b) = b {
        series.push(Series {
            values: &b.n_eff,
            style: theme.series_b(),
        });
    }
    let top = a.particles.max(b.map_or(0, |b| b.particles)) as f64;
    // Holds first, one mark per column they cover, so the peaks' marks stay on top.
    let step = (a.len / inner.width.max(1) as usize).max(1);
    let marks = a
        .so_far
        .as_ref()
        .map(|s| {
            s.symbols
                .holds
                .iter()
                .flat_map(|&(from, to)| (from..to.max(from + 1)).step_by(step))
                .map(|x| Marker {
                    x,
                    style: theme.dim(),
                    symbol: '▁',
                })
                .chain(s.symbols.peaks.iter().map(|&p| Marker {
                    x: p,
                    style: theme.mark(),
                    symbol: '▲',
                }))
                .collect()
        })
        .unwrap_or_default();
    Plot {
        series,
        x_len: a.len,
        y_range: (0.0, top),
        cursor: (a.t > 0).then(|| (a.t - 1, theme.cursor())),
        marks,
        hline: Some((a.threshold, theme.dim())),
    }
    .render(inner, f.buffer_mut());
}
