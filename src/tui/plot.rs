//! A line plot in braille dots that decimates to the screen: each dot column draws the
//! minimum to maximum of the samples it covers, so a plot of 100,000 samples costs what a
//! plot of its width does and no spike is lost.

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::Style;

pub struct Series<'a> {
    /// Values at x = 0, 1, 2, ... (the x range is given by the plot).
    pub values: &'a [f64],
    pub style: Style,
}

/// Where on the x axis to draw a vertical marker.
pub struct Marker {
    pub x: usize,
    pub style: Style,
    pub symbol: char,
}

pub struct Plot<'a> {
    pub series: Vec<Series<'a>>,
    /// Samples the x axis spans (the whole log, even while only part is known).
    pub x_len: usize,
    pub y_range: (f64, f64),
    /// A vertical line across the plot.
    pub cursor: Option<(usize, Style)>,
    /// Symbols on the bottom row.
    pub marks: Vec<Marker>,
    /// A horizontal line (e.g. a threshold).
    pub hline: Option<(f64, Style)>,
}

/// Bit of each dot in a braille cell, by (column, row).
const DOTS: [[u8; 4]; 2] = [[0x01, 0x02, 0x04, 0x40], [0x08, 0x10, 0x20, 0x80]];

impl Plot<'_> {
    /// The column (cell) an x value falls in.
    pub fn column_of(x: usize, x_len: usize, width: u16) -> u16 {
        if x_len == 0 {
            return 0;
        }
        ((x as u128 * width as u128 / x_len as u128) as u16).min(width.saturating_sub(1))
    }

    pub fn render(&self, area: Rect, buf: &mut Buffer) {
        if area.width == 0 || area.height == 0 || self.x_len == 0 {
            return;
        }
        let (w, h) = (area.width as usize, area.height as usize);
        let (dw, dh) = (2 * w, 4 * h);
        let (lo, hi) = self.y_range;
        let span = if hi > lo { hi - lo } else { 1.0 };
        let row_of = |v: f64| -> usize {
            let f = ((v - lo) / span).clamp(0.0, 1.0);
            ((1.0 - f) * (dh - 1) as f64).round() as usize
        };
        let mut cells = vec![0u8; w * h];
        let mut styles: Vec<Option<Style>> = vec![None; w * h];
        for s in &self.series {
            let mut prev: Option<usize> = None;
            for c in 0..dw {
                let a = c * self.x_len / dw;
                let b = ((c + 1) * self.x_len / dw).max(a + 1).min(self.x_len);
                if a >= s.values.len() {
                    break;
                }
                let slice = &s.values[a..b.min(s.values.len())];
                let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
                for &v in slice {
                    if v.is_finite() {
                        mn = mn.min(v);
                        mx = mx.max(v);
                    }
                }
                if !mn.is_finite() {
                    prev = None;
                    continue;
                }
                let (mut top, mut bottom) = (row_of(mx), row_of(mn));
                // Join to the previous column so the line has no gaps.
                if let Some(p) = prev {
                    top = top.min(p);
                    bottom = bottom.max(p);
                }
                prev = Some(row_of(*slice.last().unwrap_or(&mn)));
                for r in top..=bottom {
                    let (cx, cy) = (c / 2, r / 4);
                    cells[cy * w + cx] |= DOTS[c % 2][r % 4];
                    styles[cy * w + cx] = Some(s.style);
                }
            }
        }
        for cy in 0..h {
            for cx in 0..w {
                let bits = cells[cy * w + cx];
                let cell = &mut buf[(area.x + cx as u16, area.y + cy as u16)];
                if bits != 0 {
                    cell.set_char(char::from_u32(0x2800 + bits as u32).unwrap_or(' '));
                    if let Some(st) = styles[cy * w + cx] {
                        cell.set_style(st);
                    }
                }
            }
        }
        if let Some((y, style)) = self.hline {
            let cy = row_of(y) / 4;
            for cx in 0..w {
                let cell = &mut buf[(area.x + cx as u16, area.y + cy as u16)];
                if cell.symbol() == " " {
                    cell.set_char('┄').set_style(style);
                }
            }
        }
        for m in &self.marks {
            let cx = Self::column_of(m.x, self.x_len, area.width);
            buf[(area.x + cx, area.y + area.height - 1)]
                .set_char(m.symbol)
                .set_style(m.style);
        }
        if let Some((x, style)) = self.cursor {
            let cx = Self::column_of(x, self.x_len, area.width);
            for cy in 0..area.height {
                let cell = &mut buf[(area.x + cx, area.y + cy)];
                if cell.symbol() == " " || cell.symbol() == "┄" {
                    cell.set_char('│');
                }
                cell.set_style(style);
            }
        }
    }
}

/// Range of finite values, widened a little; (0, 1) for none.
pub fn range_of<'a>(series: impl IntoIterator<Item = &'a [f64]>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &v in s {
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spike_in_a_long_series_survives_decimation() {
        let mut v = vec![0.0; 100_000];
        v[54_321] = 1.0;
        let area = Rect::new(0, 0, 40, 4);
        let mut buf = Buffer::empty(area);
        Plot {
            series: vec![Series {
                values: &v,
                style: Style::default(),
            }],
            x_len: v.len(),
            y_range: (0.0, 1.0),
            cursor: None,
            marks: vec![],
            hline: None,
        }
        .render(area, &mut buf);
        // The top row is blank but for the spike's column.
        let top: Vec<u16> = (0..40u16)
            .filter(|&x| buf[(x, 0)].symbol() != " ")
            .collect();
        assert_eq!(top, vec![Plot::column_of(54_321, 100_000, 40)]);
        // The bottom row holds the flat line everywhere.
        assert!((0..40).all(|x| buf[(x, 3)].symbol() != " "));
    }
}
