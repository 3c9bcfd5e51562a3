//! Camera frames through a terminal image protocol (kitty, sixel, iTerm2) where the
//! terminal offers one, via ratatui-image; half blocks everywhere else.

use super::view::CameraView as View;
use image::{DynamicImage, RgbImage};
use ratatui::layout::Rect;
use ratatui::Frame;
use ratatui_image::picker::{Picker, ProtocolType};
use ratatui_image::protocol::StatefulProtocol;
use ratatui_image::StatefulImage;
use std::cell::RefCell;

/// How camera frames are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ImageMode {
    /// Ask the terminal (not inside tmux, where the query is unreliable); half blocks
    /// unless it answers with a graphics protocol.
    #[default]
    Auto,
    HalfBlocks,
    /// Ask the terminal even inside tmux.
    Protocol,
}

impl std::str::FromStr for ImageMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(ImageMode::Auto),
            "halfblocks" | "blocks" => Ok(ImageMode::HalfBlocks),
            "protocol" => Ok(ImageMode::Protocol),
            other => Err(format!(
                "'{other}' is not an image mode (auto, halfblocks, protocol)"
            )),
        }
    }
}

pub struct Graphics {
    picker: Picker,
    /// The encoded image and what it shows (frame stamp, overlay identity).
    cache: RefCell<Option<(u64, StatefulProtocol)>>,
}

impl Graphics {
    /// Query the terminal (call after raw mode is on and before events are read).
    pub fn query(mode: ImageMode) -> Option<Self> {
        let in_tmux = std::env::var_os("TMUX").is_some();
        if mode == ImageMode::HalfBlocks || (mode == ImageMode::Auto && in_tmux) {
            return None;
        }
        let picker = Picker::from_query_stdio().ok()?;
        (picker.protocol_type() != ProtocolType::Halfblocks).then(|| Graphics::with_picker(picker))
    }

    pub fn with_picker(picker: Picker) -> Self {
        Graphics {
            picker,
            cache: RefCell::new(None),
        }
    }

    pub fn name(&self) -> String {
        format!("{:?}", self.picker.protocol_type()).to_lowercase()
    }

    /// Draw the view's frame, saliency and goals as one image.
    pub fn render(&self, f: &mut Frame, area: Rect, v: &View) {
        let key = {
            use std::hash::{Hash, Hasher};
            let mut h = std::collections::hash_map::DefaultHasher::new();
            v.frame.stamp_ns.hash(&mut h);
            v.saliency.map(|s| s.as_ptr() as usize).hash(&mut h);
            v.grounded
                .map(|(s, g)| (s, g.u.to_bits(), g.v.to_bits()))
                .hash(&mut h);
            for g in v.projected.iter().chain(v.other_projected).take(16) {
                g.u.to_bits().hash(&mut h);
                g.v.to_bits().hash(&mut h);
            }
            h.finish()
        };
        let mut cache = self.cache.borrow_mut();
        if cache.as_ref().is_none_or(|(k, _)| *k != key) {
            *cache = Some((key, self.picker.new_resize_protocol(compose(v))));
        }
        if let Some((_, proto)) = cache.as_mut() {
            f.render_stateful_widget(StatefulImage::default(), area, proto);
        }
    }
}

/// The frame with the saliency blended in red and a cross at each projected goal (A's
/// green, B's cyan).
pub fn compose(v: &View) -> DynamicImage {
    let fr = v.frame;
    let (w, h) = (fr.width, fr.height);
    let mut img = RgbImage::from_raw(w, h, fr.rgb.clone())
        .unwrap_or_else(|| RgbImage::new(w.max(1), h.max(1)));
    if let Some(m) = v.saliency {
        let max = m.iter().copied().fold(0f32, f32::max);
        if max > 0.0 {
            let side = v.side;
            for (x, y, p) in img.enumerate_pixels_mut() {
                let s = m[(y as usize * side / h as usize) * side + x as usize * side / w as usize];
                let a = 0.75 * (s / max).clamp(0.0, 1.0);
                p.0 = [
                    (p.0[0] as f32 * (1.0 - a) + 255.0 * a) as u8,
                    (p.0[1] as f32 * (1.0 - a)) as u8,
                    (p.0[2] as f32 * (1.0 - a)) as u8,
                ];
            }
        }
    }
    let marks = v
        .other_projected
        .iter()
        .map(|g| (g, [0, 200, 255]))
        .chain(v.projected.iter().map(|g| (g, [120, 255, 0])))
        .chain(v.grounded.as_ref().map(|(_, g)| (g, [255, 0, 60])));
    for (g, colour) in marks {
        let (cx, cy) = (g.u.round() as i64, g.v.round() as i64);
        for d in -2i64..=2 {
            for (x, y) in [(cx + d, cy), (cx, cy + d)] {
                if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                    img.put_pixel(x as u32, y as u32, image::Rgb(colour));
                }
            }
        }
    }
    DynamicImage::ImageRgb8(img)
}
