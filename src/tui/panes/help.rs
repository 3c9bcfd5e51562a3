//! Help generated from the keymap.

use super::block;
use crate::tui::keymap::{compare_help_lines, help_lines};
use crate::tui::theme::Theme;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;
use ratatui::Frame;

pub fn height() -> u16 {
    (help_lines().len() + compare_help_lines().len()) as u16 + 5
}

pub fn render(f: &mut Frame, area: Rect, theme: &Theme) {
    let (help, compare) = (help_lines(), compare_help_lines());
    let w = help
        .iter()
        .chain(&compare)
        .map(|(k, _)| k.chars().count())
        .max()
        .unwrap_or(0);
    let line = |(keys, what): (String, &'static str)| {
        Line::from(vec![
            Span::styled(format!("{keys:>w$}  "), theme.title()),
            Span::raw(what),
        ])
    };
    let mut lines: Vec<Line> = help.into_iter().map(line).collect();
    lines.push(Line::styled("in the compare view (c):", theme.dim()));
    lines.extend(compare.into_iter().map(line));
    lines.push(Line::styled(
        "mouse: click a plot to go there, wheel to step; any key closes this",
        theme.dim(),
    ));
    f.render_widget(Paragraph::new(lines).block(block("keys", theme)), area);
}
