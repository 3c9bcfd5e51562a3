//! The decoders behind a video stream, one per codec, each turning the stream's samples
//! (in decode order) into pictures in display order: AV1 through rav1d (a Rust port of
//! dav1d), H.264 through OpenH264 built from its bundled source. Neither needs a system
//! library. A picture is converted to rgb8 as FFmpeg's swscale converts it by default
//! (the stream's matrix where it names BT.709, BT.601 otherwise; limited range unless the
//! stream says full), so a frame matches what LeRobot's own PyAV decode gives.

use anyhow::{anyhow, bail, Result};

/// A plane's samples and the bytes from one row to the next.
pub type Plane<'a> = (&'a [u8], usize);

/// A decoded picture's planes, 8 bits per sample, 4:2:0 or monochrome.
pub struct Yuv<'a> {
    pub width: usize,
    pub height: usize,
    pub y: Plane<'a>,
    /// Absent for a monochrome stream.
    pub uv: Option<(Plane<'a>, Plane<'a>)>,
    pub matrix: Matrix,
    pub full_range: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Matrix {
    Bt601,
    Bt709,
}

impl Yuv<'_> {
    /// The picture as rgb8 rows, in the fixed-point arithmetic of FFmpeg's swscale on
    /// x86 (what PyAV's `to_ndarray(format="rgb24")` gives, to the bit): samples scaled
    /// by 8, products kept to their high 16 bits, each chroma sample used for its 2x2
    /// pixels.
    pub fn to_rgb(&self) -> Vec<u8> {
        let (w, h) = (self.width, self.height);
        let mut out = vec![0u8; w * h * 3];
        let k = Coefficients::of(self.matrix, self.full_range);
        let high = |a: i32, b: i32| (a * b) >> 16;
        let (yp, ys) = self.y;
        for row in 0..h {
            let y_row = &yp[row * ys..row * ys + w];
            let o = &mut out[row * w * 3..(row + 1) * w * 3];
            match self.uv {
                None => {
                    for (x, &l) in y_row.iter().enumerate() {
                        let g = high(8 * l as i32 - k.y_offset, k.y).clamp(0, 255) as u8;
                        o[3 * x..3 * x + 3].fill(g);
                    }
                }
                Some(((up, us), (vp, vs))) => {
                    let c = row / 2;
                    for (x, &l) in y_row.iter().enumerate() {
                        let l = high(8 * l as i32 - k.y_offset, k.y);
                        let u = 8 * up[c * us + x / 2] as i32 - 1024;
                        let v = 8 * vp[c * vs + x / 2] as i32 - 1024;
                        let px = [
                            l + high(v, k.v_r),
                            l + high(u, k.u_g) + high(v, k.v_g),
                            l + high(u, k.u_b),
                        ];
                        for (ch, value) in px.into_iter().enumerate() {
                            o[3 * x + ch] = value.clamp(0, 255) as u8;
                        }
                    }
                }
            }
        }
        out
    }
}

/// swscale's conversion coefficients (libswscale/yuv2rgb.c), in its 16-bit fixed point.
struct Coefficients {
    y: i32,
    y_offset: i32,
    v_r: i32,
    u_g: i32,
    v_g: i32,
    u_b: i32,
}

impl Coefficients {
    fn of(matrix: Matrix, full_range: bool) -> Self {
        // swscale's table of inverse coefficients, 16.16: Cr to red, Cb to blue, and the
        // two to green.
        let [mut v_r, mut u_b, u_g, v_g]: [i64; 4] = match matrix {
            Matrix::Bt601 => [104597, 132201, 25675, 53279],
            Matrix::Bt709 => [117489, 138438, 13975, 34925],
        };
        let (mut u_g, mut v_g) = (-u_g, -v_g);
        let (mut y, mut y_offset) = (1i64 << 16, 0i64);
        if full_range {
            for c in [&mut v_r, &mut u_b, &mut u_g, &mut v_g] {
                *c = *c * 224 / 255;
            }
        } else {
            y = y * 255 / 219;
            y_offset = 16 << 16;
        }
        let round13 = |c: i64| ((c * (1 << 13) + 0x8000) >> 16) as i32;
        Coefficients {
            y: round13(y),
            y_offset: ((y_offset * 8 + 0x8000) >> 16) as i32,
            v_r: round13(v_r),
            u_g: round13(u_g),
            v_g: round13(v_g),
            u_b: round13(u_b),
        }
    }
}

/// What a decoder gives back for a sample: nothing yet, or a picture (with the display
/// time it was sent with, where the codec carries it through).
pub trait Decode: Send {
    /// Send one sample (its display time in the stream's units), and hand each picture
    /// that comes out to `picture`.
    fn send(
        &mut self,
        sample: Vec<u8>,
        pts: i64,
        picture: &mut dyn FnMut(Option<i64>, &Yuv) -> Result<()>,
    ) -> Result<()>;
    /// After the last sample: the pictures the decoder still holds.
    fn drain(&mut self, picture: &mut dyn FnMut(Option<i64>, &Yuv) -> Result<()>) -> Result<()>;
}

pub struct Av1 {
    decoder: re_rav1d::dav1d::Decoder,
}

impl Av1 {
    pub fn new(max_width: u32, max_height: u32) -> Result<Self> {
        let mut settings = re_rav1d::dav1d::Settings::new();
        // One thread and no frame delay: a picture comes out for the sample that made it,
        // so a seek decodes exactly the samples it needs.
        settings.set_n_threads(1);
        settings.set_max_frame_delay(1);
        // A damaged header cannot make the decoder allocate past the stream's own size.
        settings.set_frame_size_limit(max_width.max(16) * max_height.max(16));
        let decoder = re_rav1d::dav1d::Decoder::with_settings(&settings)
            .map_err(|e| anyhow!("AV1 decoder: {e}"))?;
        Ok(Av1 { decoder })
    }

    fn pictures(&mut self, picture: &mut dyn FnMut(Option<i64>, &Yuv) -> Result<()>) -> Result<()> {
        use re_rav1d::dav1d::{Error, PixelLayout, PlanarImageComponent as C};
        loop {
            match self.decoder.get_picture() {
                Ok(p) => {
                    if p.bits_per_component().map(|b| b.0) != Some(8) {
                        bail!(
                            "AV1: {}-bit video is not decoded (8-bit only)",
                            p.bit_depth()
                        );
                    }
                    let (w, h) = (p.width() as usize, p.height() as usize);
                    let full_range = p.color_range() == re_rav1d::dav1d::pixel::YUVRange::Full;
                    let matrix = match p.matrix_coefficients() {
                        re_rav1d::dav1d::pixel::MatrixCoefficients::BT709 => Matrix::Bt709,
                        _ => Matrix::Bt601,
                    };
                    let y = p.plane(C::Y);
                    let (u, v);
                    let uv = match p.pixel_layout() {
                        PixelLayout::I400 => None,
                        PixelLayout::I420 => {
                            u = p.plane(C::U);
                            v = p.plane(C::V);
                            Some((
                                (u.as_ref(), p.stride(C::U) as usize),
                                (v.as_ref(), p.stride(C::V) as usize),
                            ))
                        }
                        other => bail!("AV1: chroma layout {other:?} is not decoded (4:2:0 only)"),
                    };
                    let yuv = Yuv {
                        width: w,
                        height: h,
                        y: (y.as_ref(), p.stride(C::Y) as usize),
                        uv,
                        matrix,
                        full_range,
                    };
                    check_planes(&yuv)?;
                    picture(p.timestamp(), &yuv)?;
                }
                Err(Error::Again) => return Ok(()),
                Err(e) => bail!("AV1: {e}"),
            }
        }
    }
}

impl Decode for Av1 {
    fn send(
        &mut self,
        sample: Vec<u8>,
        pts: i64,
        picture: &mut dyn FnMut(Option<i64>, &Yuv) -> Result<()>,
    ) -> Result<()> {
        use re_rav1d::dav1d::Error;
        let mut sent = self.decoder.send_data(sample, None, Some(pts), None);
        loop {
            match sent {
                Ok(()) => return self.pictures(picture),
                Err(Error::Again) => {
                    // The decoder is full: take its pictures, then give it the rest.
                    self.pictures(picture)?;
                    sent = self.decoder.send_pending_data();
                }
                Err(e) => bail!("AV1: {e}"),
            }
        }
    }

    fn drain(&mut self, picture: &mut dyn FnMut(Option<i64>, &Yuv) -> Result<()>) -> Result<()> {
        self.pictures(picture)
    }
}

pub struct H264 {
    decoder: openh264::decoder::Decoder,
    /// Each sample's NAL units are length-prefixed with this many bytes (from avcC).
    length_size: usize,
    /// The parameter sets, as Annex B, sent before the first sample after a reset.
    headers: Vec<u8>,
    sent_headers: bool,
}

impl H264 {
    /// A decoder of samples whose NAL units are prefixed with `length_size` bytes, given
    /// the stream's parameter sets (SPS then PPS, without start codes).
    pub fn new(length_size: usize, parameter_sets: &[&[u8]]) -> Result<Self> {
        if !(1..=4).contains(&length_size) {
            bail!("H.264: NAL length size {length_size} (1 to 4 bytes)");
        }
        let mut headers = Vec::new();
        for nal in parameter_sets {
            headers.extend_from_slice(&[0, 0, 0, 1]);
            headers.extend_from_slice(nal);
        }
        let decoder =
            openh264::decoder::Decoder::new().map_err(|e| anyhow!("H.264 decoder: {e}"))?;
        Ok(H264 {
            decoder,
            length_size,
            headers,
            sent_headers: false,
        })
    }

    /// A sample's length-prefixed NAL units as Annex B (start codes), each length checked.
    fn annex_b(&self, sample: &[u8]) -> Result<Vec<u8>> {
        let mut out = Vec::with_capacity(sample.len() + 16);
        let mut at = 0;
        while at < sample.len() {
            if at + self.length_size > sample.len() {
                bail!("H.264: a NAL unit's length is cut off at byte {at}");
            }
            let len = sample[at..at + self.length_size]
                .iter()
                .fold(0usize, |a, &b| (a << 8) | b as usize);
            at += self.length_size;
            if len > sample.len() - at {
                bail!(
                    "H.264: a NAL unit of {len} bytes at byte {at} runs past its sample ({} bytes)",
                    sample.len()
                );
            }
            out.extend_from_slice(&[0, 0, 0, 1]);
            out.extend_from_slice(&sample[at..at + len]);
            at += len;
        }
        Ok(out)
    }
}

fn h264_picture(
    yuv: &openh264::decoder::DecodedYUV,
    picture: &mut dyn FnMut(Option<i64>, &Yuv) -> Result<()>,
) -> Result<()> {
    use openh264::formats::YUVSource;
    let (w, h) = yuv.dimensions();
    let (ys, us, vs) = yuv.strides();
    let out = Yuv {
        width: w,
        height: h,
        y: (yuv.y(), ys),
        uv: Some(((yuv.u(), us), (yuv.v(), vs))),
        matrix: Matrix::Bt601,
        full_range: false,
    };
    check_planes(&out)?;
    picture(None, &out)
}

impl Decode for H264 {
    fn send(
        &mut self,
        sample: Vec<u8>,
        _pts: i64,
        picture: &mut dyn FnMut(Option<i64>, &Yuv) -> Result<()>,
    ) -> Result<()> {
        let mut bytes = if self.sent_headers {
            Vec::new()
        } else {
            self.headers.clone()
        };
        self.sent_headers = true;
        bytes.extend(self.annex_b(&sample)?);
        let decoded = self
            .decoder
            .decode_with_options(
                &bytes,
                openh264::decoder::DecodeOptions::new()
                    .flush_after_decode(openh264::decoder::Flush::NoFlush),
            )
            .map_err(|e| anyhow!("H.264: {e}"))?;
        if let Some(yuv) = decoded {
            h264_picture(&yuv, picture)?;
        }
        Ok(())
    }

    fn drain(&mut self, picture: &mut dyn FnMut(Option<i64>, &Yuv) -> Result<()>) -> Result<()> {
        let left = self
            .decoder
            .flush_remaining()
            .map_err(|e| anyhow!("H.264: {e}"))?;
        for yuv in &left {
            h264_picture(yuv, picture)?;
        }
        Ok(())
    }
}

/// The planes hold the rows the picture's size says (a decoder's own output, checked
/// once rather than trusted at every pixel).
fn check_planes(p: &Yuv) -> Result<()> {
    let need = |(data, stride): Plane, w: usize, h: usize| {
        h == 0 || (stride >= w && data.len() >= (h - 1) * stride + w)
    };
    if p.width == 0 || p.height == 0 || !need(p.y, p.width, p.height) {
        bail!(
            "decoded picture {}x{} has a short luma plane",
            p.width,
            p.height
        );
    }
    if let Some((u, v)) = p.uv {
        let (cw, ch) = (p.width.div_ceil(2), p.height.div_ceil(2));
        if !need(u, cw, ch) || !need(v, cw, ch) {
            bail!(
                "decoded picture {}x{} has short chroma planes",
                p.width,
                p.height
            );
        }
    }
    Ok(())
}
