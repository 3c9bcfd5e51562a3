//! One joint over the whole log: its angle, the MAP goal so far, and below them the MAP
//! gain.

use super::block;
use crate::tui::plot::{range_of, Plot, Series};
use crate::tui::state::State;
use crate::tui::theme::Theme;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::Frame;

pub fn render(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let Some(a) = st.a.snap.as_ref() else {
        f.render_widget(block("joint", theme), area);
        return;
    };
    let d = a.dof();
    if d == 0 {
        f.render_widget(block("joint: none modelled", theme), area);
        return;
    }
    if a.arms.len() == 2 {
        // A strip per arm: the chosen joint's place within each arm (j/k walk both).
        let halves = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
            .split(area);
        for ((side, columns), half) in a.arms.iter().zip(halves.iter()) {
            if columns.is_empty() {
                continue;
            }
            let k = st.joint % columns.len();
            let label = format!("{side} arm, joint {}/{}", k + 1, columns.len());
            joint_strip(f, *half, st, theme, columns[k].min(d - 1), &label);
        }
        return;
    }
    let j = st.joint.min(d - 1);
    joint_strip(f, area, st, theme, j, &format!("joint {}/{}", j + 1, d));
}

/// One joint's angle and MAP goal over the log, and the MAP gain below them.
fn joint_strip(f: &mut Frame, area: Rect, st: &State, theme: &Theme, j: usize, label: &str) {
    let Some(a) = st.a.snap.as_ref() else {
        return;
    };
    let d = a.dof();
    let angle: Vec<f64> = a.positions.chunks(d).map(|p| p[j]).collect();
    let goal: Vec<f64> = a.map_goal.chunks(d).map(|g| g[j]).collect();
    let now = a.t.saturating_sub(1);
    let title = Line::from(vec![
        Span::raw(format!("{label} {} (j/k): ", a.joints[j])),
        Span::raw(format!(
            "angle {:.3} ",
            angle.get(now).copied().unwrap_or(f64::NAN)
        )),
        Span::styled(
            format!("MAP goal {:.3} ", goal.last().copied().unwrap_or(f64::NAN)),
            theme.goal(),
        ),
        Span::styled(
            format!(
                "gain {:.2}/s",
                a.map_gain.last().copied().unwrap_or(f64::NAN)
            ),
            theme.series_a(),
        ),
    ]);
    let blk = block(title, theme);
    let inner = blk.inner(area);
    f.render_widget(blk, area);
    let parts = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Percentage(70), Constraint::Percentage(30)])
        .split(inner);
    let cursor = (a.t > 0).then(|| (now, theme.cursor()));
    Plot {
        y_range: range_of([angle.as_slice(), goal.as_slice()]),
        series: vec![
            Series {
                values: &angle,
                style: theme.dim(),
            },
            Series {
                values: &goal,
                style: theme.goal(),
            },
        ],
        x_len: a.len,
        cursor,
        marks: vec![],
        hline: None,
    }
    .render(parts[0], f.buffer_mut());
    Plot {
        y_range: range_of([a.map_gain.as_slice()]),
        series: vec![Series {
            values: &a.map_gain,
            style: theme.series_a(),
        }],
        x_len: a.len,
        cursor,
        marks: vec![],
        hline: None,
    }
    .render(parts[1], f.buffer_mut());
}
