//! The status line (log, prior, N, seed, t / T, speed, A/B difference) and the message
//! line (prompts, results, errors).

use crate::tui::state::State;
use crate::tui::theme::Theme;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;
use ratatui::Frame;

pub fn status_text(st: &State) -> String {
    let side = |s: &crate::tui::state::Side| -> String {
        match (&s.snap, &s.busy, &s.error) {
            (_, _, Some(e)) => format!("{}: failed: {e}", s.label()),
            (None, Some(b), _) => format!("{}: {b}...", s.label()),
            (Some(_), _, _) if s.live.is_some() => {
                format!("{}: {}", s.label(), s.live.as_deref().unwrap_or_default())
            }
            (Some(sn), _, _) => {
                let time = sn.times.get(sn.t.saturating_sub(1)).copied().unwrap_or(0.0);
                format!(
                    "{} t {}/{} ({time:.2} s){}",
                    s.label(),
                    sn.t,
                    sn.len,
                    if sn.done { " done" } else { "" }
                )
            }
            (None, None, _) => s.label(),
        }
    };
    let mut text = format!("{} | {}", st.log_name, side(&st.a));
    if let Some(e) = &st.execution {
        text.push_str(&format!(" | {e}"));
    }
    if let Some(b) = &st.b {
        text.push_str(&format!(" | B {}", side(b)));
        if let (Some(x), Some(y)) = (&st.a.snap, &b.snap) {
            let n = |s: &crate::tui::view::ShownRun| s.n_eff.last().copied().unwrap_or(f64::NAN);
            let tr = |s: &crate::tui::view::ShownRun| {
                s.so_far.as_ref().map_or(0, |f| f.symbols.trace.len())
            };
            let k = |s: &crate::tui::view::ShownRun| {
                s.so_far.as_ref().map_or(0, |f| f.symbols.clustering.k)
            };
            text.push_str(&format!(
                " | A−B: N_eff {:+.1}, trace {} vs {}, K {} vs {}",
                n(x) - n(y),
                tr(x),
                tr(y),
                k(x),
                k(y)
            ));
        }
    }
    text.push_str(&format!(
        " | {} {:.0} steps/s | ? help",
        if st.playing { "▶ playing" } else { "paused" },
        st.speed
    ));
    text
}

pub fn render(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    f.render_widget(Paragraph::new(status_text(st)).style(theme.status()), area);
}

pub fn render_message(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let line = match (&st.prompt, &st.message) {
        (Some((kind, text)), _) => Line::from(vec![
            Span::styled(kind.label(), theme.title()),
            Span::raw(text.clone()),
            Span::styled("█", theme.dim()),
        ]),
        (None, Some(m)) => Line::raw(m.clone()),
        (None, None) => {
            let e = st.sides().find_map(|s| s.error.clone());
            match e {
                Some(e) => Line::styled(e, theme.warning()),
                None => Line::styled("space run/pause  l/h step  L/H 10  ]/[ 100  n/p peaks  t time  : settings  b A/B  s save  c compare  e export  q quit", theme.dim()),
            }
        }
    };
    f.render_widget(Paragraph::new(line), area);
}
