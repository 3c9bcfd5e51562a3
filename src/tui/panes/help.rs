//! Help generated from the keymap.

use super::block;
use crate::tui::keymap::help_lines;
use crate::tui::theme::Theme;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;
use ratatui::Frame;

pub fn height() -> u16 {
    help_lines().len() as u16 + 4
}

pub fn render(f: &mut Frame, area: Rect, theme: &Theme) {
    let help = help_lines();
    let w = help
        .iter()
        .map(|(k, _)| k.chars().count())
        .max()
        .unwrap_or(0);
    let mut lines: Vec<Line> = help
        .into_iter()
        .map(|(keys, what)| {
            Line::from(vec![
                Span::styled(format!("{keys:>w$}  "), theme.title()),
                Span::raw(what),
            ])
        })
        .collect();
    lines.push(Line::styled(
        "mouse: click a plot to go there, wheel to step; any key closes this",
        theme.dim(),
    ));
    f.render_widget(Paragraph::new(lines).block(block("keys", theme)), area);
}
