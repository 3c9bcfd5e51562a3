//! Segmentations on the N_eff plot's time axis: Funnel's controllers so far, and the
//! linear-Gaussian baseline's models, each segment coloured by its label.

use crate::tui::plot::Plot;
use crate::tui::state::State;
use crate::tui::theme::Theme;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::Frame;

/// The label in force in each of `width` columns over `len` samples.
fn columns(segments: &[(usize, usize)], len: usize, width: u16, upto: usize) -> Vec<Option<usize>> {
    (0..width)
        .map(|c| {
            let s = (c as usize * len) / width.max(1) as usize;
            if s >= upto {
                return None;
            }
            segments
                .iter()
                .rev()
                .find(|seg| seg.0 <= s)
                .map(|seg| seg.1)
        })
        .collect()
}

pub fn render(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let Some(a) = st.a.snap.as_ref() else { return };
    let funnel: Option<Vec<(usize, usize)>> = a.so_far.as_ref().map(|s| {
        std::iter::once(0)
            .chain(s.symbols.boundaries.iter().copied())
            .zip(s.symbols.trace.iter().copied())
            .collect()
    });
    let upto = a
        .so_far
        .as_ref()
        .map_or(0, |s| if s.is_final { a.len } else { s.upto });
    // The same columns as the N_eff plot above; names are written over the first cells.
    let plot = area;
    let rows: Vec<(String, Option<Vec<Option<usize>>>)> = vec![
        (
            "Funnel".into(),
            funnel.map(|s| columns(&s, a.len, plot.width, upto)),
        ),
        (
            st.baseline
                .as_ref()
                .map_or("LGS ...".into(), |b| b.0.clone()),
            st.baseline
                .as_ref()
                .map(|b| columns(&b.1, a.len, plot.width, a.len)),
        ),
    ];
    let buf = f.buffer_mut();
    for (r, (name, cols)) in rows.iter().enumerate().take(area.height as usize) {
        let y = area.y + r as u16;
        if let Some(cols) = cols {
            for (c, label) in cols.iter().enumerate() {
                let Some(l) = label else { continue };
                let cell = &mut buf[(plot.x + c as u16, y)];
                if theme.has_color() {
                    cell.set_char('█')
                        .set_style(Style::default().fg(Color::Indexed(
                            [39, 208, 118, 196, 141, 220, 51, 205, 250, 130][l % 10],
                        )));
                } else {
                    cell.set_char(char::from_digit((*l % 36) as u32, 36).unwrap_or('?'));
                }
            }
        }
        for (i, ch) in format!(" {name} ")
            .chars()
            .take(area.width as usize / 4)
            .enumerate()
        {
            buf[(area.x + i as u16, y)]
                .set_char(ch)
                .set_style(theme.status());
        }
    }
    if a.t > 0 && area.height > 0 {
        let cx = Plot::column_of(a.t - 1, a.len, plot.width);
        for r in 0..area.height.min(2) {
            buf[(plot.x + cx, area.y + r)].set_style(theme.cursor());
        }
    }
}
