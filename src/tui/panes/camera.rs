//! The camera image at the current step in half blocks (two pixels a cell), the
//! attribution saliency overlaid in red, and the heaviest particles' goals as projected
//! through forward kinematics and the camera (+; in A/B mode B's as x). Without colour,
//! a luminance ramp.

use super::block;
use crate::tui::state::State;
use crate::tui::theme::Theme;
use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::widgets::Paragraph;
use ratatui::Frame;

pub use crate::tui::view::CameraView as View;

/// " NAME (i/n, C: next)" where the recording has several cameras, " NAME" where it names
/// its one.
fn camera_name(snap: Option<&crate::tui::view::ShownRun>) -> String {
    let Some(o) = snap else {
        return String::new();
    };
    match (o.camera.as_str(), o.cameras) {
        (name, n) if n > 1 => format!(" {name} ({}/{n}, C: next)", o.camera_index + 1),
        ("", _) => String::new(),
        (name, _) => format!(" {name}"),
    }
}

pub fn render(f: &mut Frame, area: Rect, st: &State, theme: &Theme) {
    let a = st.a.snap.as_ref();
    let b_snap = st.b.as_ref().and_then(|b| b.snap.as_ref());
    // A's frame and goals (+), and in A/B mode B's goals (x), so a user sees where each
    // prior put its goals; the saliency is A's, or B's when only B is on attribution.
    let b = b_snap.filter(|b| b.saliency.is_some() && a.is_some_and(|a| a.saliency.is_none()));
    let overlay = b.or(a);
    let view = a.and_then(|a| a.frame.as_deref()).map(|frame| View {
        frame,
        saliency: overlay.and_then(|s| s.saliency.as_deref().map(|v| v.as_slice())),
        side: overlay.map_or(64, |s| s.saliency_side),
        projected: a.map_or(&[][..], |s| s.projected.as_slice()),
        other_projected: b_snap.map_or(&[][..], |s| s.projected.as_slice()),
        grounded: a.and_then(|a| a.grounded),
    });
    let title = match &view {
        Some(v) => {
            let note = st
                .camera_note
                .as_ref()
                .map_or(String::new(), |_| ", no goals: no URDF (--urdf)".into());
            format!(
                "camera{} t = {:.2} s{}{}",
                camera_name(a),
                v.frame.time,
                match (v.saliency.is_some(), b.is_some()) {
                    (true, true) => ", B's saliency in red",
                    (true, false) => ", saliency in red",
                    _ => "",
                },
                match (v.projected.is_empty(), v.other_projected.is_empty()) {
                    (true, true) => "",
                    (false, true) => ", + particle goals",
                    (true, false) => ", x B's particle goals",
                    (false, false) => ", + A's and x B's particle goals",
                }
            ) + &note
                + &v.grounded.map_or(String::new(), |(s, _)| {
                    format!(", G grounded goal of symbol {s}")
                })
                + &st
                    .graphics
                    .as_ref()
                    .map_or(String::new(), |g| format!(" [{}]", g.name()))
        }
        None => format!("camera{}", camera_name(a)),
    };
    let blk = block(title, theme);
    let inner = blk.inner(area);
    f.render_widget(blk, area);
    match view {
        Some(v) => match &st.graphics {
            Some(g) => g.render(f, inner, &v),
            None => draw(&v, inner, f.buffer_mut(), theme),
        },
        None if a.is_some() => f.render_widget(
            Paragraph::new(match &st.camera_note {
                Some(note) => format!("no camera image at this step; {note}"),
                None => "no camera image at this step (the log has none, or none yet)".into(),
            })
            .wrap(ratatui::widgets::Wrap { trim: true })
            .style(theme.dim()),
            inner,
        ),
        None => {}
    }
}

/// Draw the frame into `area`, keeping its aspect ratio.
pub fn draw(v: &View, area: Rect, buf: &mut Buffer, theme: &Theme) {
    let fr = v.frame;
    let (iw, ih) = (fr.width as usize, fr.height as usize);
    if iw == 0 || ih == 0 || area.width == 0 || area.height == 0 {
        return;
    }
    // Pixels on screen: one per column, two per row.
    let scale = (area.width as f64 / iw as f64).min(2.0 * area.height as f64 / ih as f64);
    let (cols, rows) = (
        ((iw as f64 * scale) as usize).max(1),
        ((ih as f64 * scale / 2.0) as usize).max(1),
    );
    let sal_max = v
        .saliency
        .map(|m| m.iter().copied().fold(0f32, f32::max))
        .filter(|m| *m > 0.0);
    let side = v.side;
    let pixel = |x: usize, y: usize| -> (u8, u8, u8) {
        let (px, py) = (
            ((x as f64 + 0.5) / scale) as usize,
            ((y as f64 + 0.5) / scale) as usize,
        );
        let (px, py) = (px.min(iw - 1), py.min(ih - 1));
        let i = 3 * (py * iw + px);
        let (mut r, mut g, mut b) = (fr.rgb[i] as f32, fr.rgb[i + 1] as f32, fr.rgb[i + 2] as f32);
        if let (Some(m), Some(max)) = (v.saliency, sal_max) {
            let a = 0.75 * (m[(py * side / ih) * side + px * side / iw] / max).clamp(0.0, 1.0);
            r = r * (1.0 - a) + 255.0 * a;
            g *= 1.0 - a;
            b *= 1.0 - a;
        }
        (r as u8, g as u8, b as u8)
    };
    const RAMP: &[u8] = b" .:-=+*#%@";
    for cy in 0..rows.min(area.height as usize) {
        for cx in 0..cols.min(area.width as usize) {
            let (top, bottom) = (pixel(cx, 2 * cy), pixel(cx, 2 * cy + 1));
            let cell = &mut buf[(area.x + cx as u16, area.y + cy as u16)];
            if theme.has_color() {
                cell.set_char('▀')
                    .set_fg(theme.rgb(top.0, top.1, top.2))
                    .set_bg(theme.rgb(bottom.0, bottom.1, bottom.2));
            } else {
                let lum =
                    |p: (u8, u8, u8)| 0.299 * p.0 as f32 + 0.587 * p.1 as f32 + 0.114 * p.2 as f32;
                let l = (lum(top) + lum(bottom)) / 2.0 / 256.0;
                cell.set_char(RAMP[((l * RAMP.len() as f32) as usize).min(RAMP.len() - 1)] as char);
            }
        }
    }
    let marks = v
        .other_projected
        .iter()
        .map(|g| (g, 'x', theme.dim()))
        .chain(v.projected.iter().map(|g| (g, '+', theme.mark())))
        .chain(v.grounded.as_ref().map(|(_, g)| (g, 'G', theme.cursor())));
    for (g, ch, style) in marks {
        let (x, y) = (
            (g.u as f64 * scale) as usize,
            (g.v as f64 * scale / 2.0) as usize,
        );
        if x < cols.min(area.width as usize) && y < rows.min(area.height as usize) {
            let cell = &mut buf[(area.x + x as u16, area.y + y as u16)];
            cell.set_char(ch).set_style(style);
            if theme.has_color() {
                cell.set_bg(ratatui::style::Color::Reset);
            }
        }
    }
}
