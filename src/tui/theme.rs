//! Colours for the terminal at hand: 256 colours by default (SSH does not forward
//! COLORTERM), 24-bit when the terminal says so or the user asks, and with NO_COLOR a
//! theme of modifiers only.

use ratatui::style::{Color, Modifier, Style};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColorMode {
    None,
    Indexed256,
    TrueColor,
}

impl ColorMode {
    /// NO_COLOR wins, then an explicit choice, then COLORTERM.
    pub fn detect(requested: Option<&str>) -> Result<Self, String> {
        if std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()) {
            return Ok(ColorMode::None);
        }
        match requested {
            Some("truecolor" | "24bit") => Ok(ColorMode::TrueColor),
            Some("256") => Ok(ColorMode::Indexed256),
            Some("none" | "never") => Ok(ColorMode::None),
            Some("auto") | None => Ok(match std::env::var("COLORTERM").as_deref() {
                Ok("truecolor" | "24bit") => ColorMode::TrueColor,
                _ => ColorMode::Indexed256,
            }),
            Some(other) => Err(format!(
                "'{other}' is not a colour mode (auto, 256, truecolor, none)"
            )),
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct Theme {
    pub mode: ColorMode,
}

/// The xterm 256-colour palette index nearest an RGB colour (6x6x6 cube or grey ramp).
pub fn xterm_index(r: u8, g: u8, b: u8) -> u8 {
    let level = |v: u8| -> u8 {
        if v < 48 {
            0
        } else if v < 115 {
            1
        } else {
            (v - 35) / 40
        }
    };
    let (lr, lg, lb) = (level(r), level(g), level(b));
    let cube = 16 + 36 * lr + 6 * lg + lb;
    let to = |l: u8| if l == 0 { 0 } else { 55 + 40 * l as i32 };
    let cube_err =
        (to(lr) - r as i32).pow(2) + (to(lg) - g as i32).pow(2) + (to(lb) - b as i32).pow(2);
    let mean = (r as i32 + g as i32 + b as i32) / 3;
    let grey = if mean < 8 {
        0
    } else if mean > 238 {
        23
    } else {
        (mean - 8) / 10
    };
    let gv = 8 + 10 * grey;
    let grey_err = 3 * (gv - mean).pow(2)
        + (r as i32 - mean).pow(2)
        + (g as i32 - mean).pow(2)
        + (b as i32 - mean).pow(2);
    if grey_err < cube_err {
        232 + grey as u8
    } else {
        cube
    }
}

impl Theme {
    pub fn new(mode: ColorMode) -> Self {
        Theme { mode }
    }
    pub fn has_color(&self) -> bool {
        self.mode != ColorMode::None
    }
    pub fn rgb(&self, r: u8, g: u8, b: u8) -> Color {
        match self.mode {
            ColorMode::TrueColor => Color::Rgb(r, g, b),
            ColorMode::Indexed256 => Color::Indexed(xterm_index(r, g, b)),
            ColorMode::None => Color::Reset,
        }
    }
    fn fg(&self, c: Color) -> Style {
        if self.has_color() {
            Style::default().fg(c)
        } else {
            Style::default()
        }
    }
    /// Series A (and the single run).
    pub fn series_a(&self) -> Style {
        self.fg(Color::Indexed(39))
    }
    /// Series B in A/B mode.
    pub fn series_b(&self) -> Style {
        if self.has_color() {
            self.fg(Color::Indexed(208))
        } else {
            Style::default().add_modifier(Modifier::DIM)
        }
    }
    pub fn goal(&self) -> Style {
        self.fg(Color::Indexed(214))
    }
    pub fn cursor(&self) -> Style {
        if self.has_color() {
            Style::default().fg(Color::Indexed(196))
        } else {
            Style::default().add_modifier(Modifier::BOLD)
        }
    }
    pub fn mark(&self) -> Style {
        if self.has_color() {
            Style::default().fg(Color::Indexed(118))
        } else {
            Style::default().add_modifier(Modifier::BOLD)
        }
    }
    pub fn dim(&self) -> Style {
        if self.has_color() {
            Style::default().fg(Color::Indexed(244))
        } else {
            Style::default().add_modifier(Modifier::DIM)
        }
    }
    pub fn title(&self) -> Style {
        Style::default().add_modifier(Modifier::BOLD)
    }
    /// The instruction running now, the selected row.
    pub fn highlight(&self) -> Style {
        if self.has_color() {
            Style::default()
                .fg(Color::Indexed(16))
                .bg(Color::Indexed(214))
                .add_modifier(Modifier::BOLD)
        } else {
            Style::default().add_modifier(Modifier::REVERSED | Modifier::BOLD)
        }
    }
    pub fn status(&self) -> Style {
        if self.has_color() {
            Style::default()
                .fg(Color::Indexed(255))
                .bg(Color::Indexed(236))
        } else {
            Style::default().add_modifier(Modifier::REVERSED)
        }
    }
    pub fn warning(&self) -> Style {
        if self.has_color() {
            Style::default()
                .fg(Color::Indexed(203))
                .add_modifier(Modifier::BOLD)
        } else {
            Style::default().add_modifier(Modifier::BOLD | Modifier::UNDERLINED)
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn nearest_palette_entries() {
        assert_eq!(super::xterm_index(0, 0, 0), 16);
        assert_eq!(super::xterm_index(255, 0, 0), 196);
        assert_eq!(super::xterm_index(255, 255, 255), 231);
        assert_eq!(super::xterm_index(128, 128, 128), 244);
    }
}
