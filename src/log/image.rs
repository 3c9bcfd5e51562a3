use super::ros;
use anyhow::{bail, Context, Result};

/// A camera image as rgb8, on the demonstration's clock.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub stamp_ns: u64,
    /// Seconds since the first joint sample.
    pub time: f64,
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Frame {
    pub fn from_raw(m: &ros::Image, stamp_ns: u64) -> Result<Frame> {
        let (w, h) = (m.width as usize, m.height as usize);
        let channels = match m.encoding.as_str() {
            "rgb8" | "bgr8" => 3,
            "rgba8" | "bgra8" => 4,
            "mono8" | "8UC1" => 1,
            other => {
                bail!("Image encoding '{other}' is not supported (rgb8, bgr8, rgba8, bgra8, mono8)")
            }
        };
        let step = m.step as usize;
        if step < w * channels || m.data.len() < step * h {
            bail!(
                "Image {}x{} {} needs {} bytes with step {}, has {}",
                w,
                h,
                m.encoding,
                step * h,
                step,
                m.data.len()
            );
        }
        if m.encoding == "rgb8" {
            // Already the layout Funnel keeps: copy rows (padding, if any, dropped).
            let rgb = if step == w * 3 {
                m.data[..w * h * 3].to_vec()
            } else {
                (0..h)
                    .flat_map(|y| &m.data[y * step..y * step + w * 3])
                    .copied()
                    .collect()
            };
            return Ok(Frame {
                stamp_ns,
                time: 0.0,
                width: m.width,
                height: m.height,
                rgb,
            });
        }
        let mut rgb = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            let row = &m.data[y * step..y * step + w * channels];
            for px in row.chunks_exact(channels) {
                match m.encoding.as_str() {
                    "rgb8" | "rgba8" => rgb.extend_from_slice(&px[..3]),
                    "bgr8" | "bgra8" => rgb.extend_from_slice(&[px[2], px[1], px[0]]),
                    _ => rgb.extend_from_slice(&[px[0], px[0], px[0]]),
                }
            }
        }
        Ok(Frame {
            stamp_ns,
            time: 0.0,
            width: m.width,
            height: m.height,
            rgb,
        })
    }

    pub fn from_compressed(m: &ros::CompressedImage, stamp_ns: u64) -> Result<Frame> {
        let fmt = m.format.to_ascii_lowercase();
        if fmt.contains("png") {
            let decoder = png::Decoder::new(std::io::Cursor::new(&m.data));
            let mut reader = decoder.read_info().context("CompressedImage: PNG header")?;
            let mut buf = vec![0; reader.output_buffer_size()];
            let info = reader
                .next_frame(&mut buf)
                .context("CompressedImage: PNG data")?;
            if info.bit_depth != png::BitDepth::Eight {
                bail!(
                    "CompressedImage: PNG bit depth {:?} is not supported (8-bit only)",
                    info.bit_depth
                );
            }
            let ch = info.color_type.samples();
            let data = &buf[..info.buffer_size()];
            let rgb = to_rgb(
                data,
                ch,
                info.width as usize * ch,
                info.width as usize,
                info.height as usize,
            );
            Ok(Frame {
                stamp_ns,
                time: 0.0,
                width: info.width,
                height: info.height,
                rgb,
            })
        } else if fmt.contains("jpeg") || fmt.contains("jpg") {
            let mut d = jpeg_decoder::Decoder::new(std::io::Cursor::new(&m.data));
            let pixels = d.decode().context("CompressedImage: JPEG data")?;
            let info = d.info().context("CompressedImage: JPEG header")?;
            let ch = match info.pixel_format {
                jpeg_decoder::PixelFormat::L8 => 1,
                jpeg_decoder::PixelFormat::RGB24 => 3,
                other => bail!("CompressedImage: JPEG pixel format {other:?} is not supported"),
            };
            let (w, h) = (info.width as usize, info.height as usize);
            let rgb = to_rgb(&pixels, ch, w * ch, w, h);
            Ok(Frame {
                stamp_ns,
                time: 0.0,
                width: w as u32,
                height: h as u32,
                rgb,
            })
        } else {
            bail!(
                "CompressedImage format '{}' is not supported (png, jpeg)",
                m.format
            )
        }
    }

    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

fn to_rgb(data: &[u8], ch: usize, step: usize, w: usize, h: usize) -> Vec<u8> {
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let p = &data[y * step + x * ch..];
            match ch {
                1 | 2 => rgb.extend_from_slice(&[p[0], p[0], p[0]]),
                _ => rgb.extend_from_slice(&p[..3]),
            }
        }
    }
    rgb
}

/// The camera frames of a log, indexed at load and decoded when asked: a long recording
/// never holds its images in memory. Recently decoded frames are cached up to a byte
/// budget, and the last decompressed chunk is kept so that neighbouring frames cost one
/// decompression. The frames are a log's image messages or a dataset camera's video.
pub struct ImageStore {
    log: std::sync::Arc<super::mcap_scan::LogData>,
    #[cfg(feature = "video")]
    video: Option<std::sync::Arc<super::video::VideoStream>>,
    /// The camera, as the log or dataset names it.
    camera: String,
    entries: Vec<ImageEntry>,
    cache: std::sync::Mutex<FrameCache>,
}

#[derive(Debug, Clone, Copy)]
struct ImageEntry {
    stamp_ns: u64,
    time: f64,
    at: FrameAt,
}

#[derive(Debug, Clone, Copy)]
enum FrameAt {
    Message {
        at: super::mcap_scan::MessageAt,
        compressed: bool,
    },
    /// A frame of the video, in display order.
    #[cfg_attr(not(feature = "video"), allow(dead_code))]
    Video(usize),
}

struct FrameCache {
    budget: usize,
    bytes: usize,
    /// Most recently used last.
    frames: Vec<(usize, std::sync::Arc<Frame>)>,
    chunk: Option<(usize, u64, std::sync::Arc<Vec<u8>>)>,
}

impl std::fmt::Debug for ImageStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ImageStore({} frames)", self.entries.len())
    }
}

/// The log of a store whose frames are not a log's messages.
fn no_log() -> std::sync::Arc<super::mcap_scan::LogData> {
    std::sync::Arc::new(super::mcap_scan::LogData {
        files: vec![],
        open_ended: false,
        sqlite: vec![],
    })
}

/// Default byte budget of decoded frames kept in memory.
pub const FRAME_CACHE_BYTES: usize = 64 << 20;

impl ImageStore {
    pub fn empty() -> Self {
        ImageStore::new(no_log(), 0)
    }

    pub(crate) fn new(log: std::sync::Arc<super::mcap_scan::LogData>, cache_bytes: usize) -> Self {
        ImageStore {
            log,
            #[cfg(feature = "video")]
            video: None,
            camera: String::new(),
            entries: vec![],
            cache: std::sync::Mutex::new(FrameCache {
                budget: cache_bytes,
                bytes: 0,
                frames: vec![],
                chunk: None,
            }),
        }
    }

    /// The frames of `video` shown from `from_s` up to `to_s` seconds into its file (an
    /// episode's stretch of a camera's video), on a clock `offset_s` earlier (the
    /// episode's own time of its first row), stamped from `start_ns`.
    #[cfg(feature = "video")]
    pub(crate) fn of_video(
        video: std::sync::Arc<super::video::VideoStream>,
        camera: &str,
        (from_s, to_s): (f64, f64),
        offset_s: f64,
        start_ns: u64,
        cache_bytes: usize,
    ) -> Self {
        let mut store = ImageStore::new(no_log(), cache_bytes);
        store.camera = camera.to_string();
        // Half a frame's slack either side, as LeRobot's own decoder allows.
        let slack = 0.5 / video.fps().max(1.0);
        for i in 0..video.len() {
            let t = video.time(i);
            if t + slack >= from_s && t < to_s - slack {
                let time = t - from_s - offset_s;
                store.entries.push(ImageEntry {
                    stamp_ns: (start_ns as f64 + time * 1e9).max(0.0) as u64,
                    time,
                    at: FrameAt::Video(i),
                });
            }
        }
        store.video = Some(video);
        store
    }

    /// The camera the frames are from, as the log or dataset names it ("" if not named).
    pub fn camera(&self) -> &str {
        &self.camera
    }

    pub(crate) fn push(
        &mut self,
        stamp_ns: u64,
        at: super::mcap_scan::MessageAt,
        compressed: bool,
    ) {
        self.entries.push(ImageEntry {
            stamp_ns,
            time: 0.0,
            at: FrameAt::Message { at, compressed },
        });
    }

    /// Keep only the frames stamped from `from_ns` up to `to_ns` (a window of the log).
    pub(crate) fn keep_between(&mut self, from_ns: u64, to_ns: u64) {
        self.entries
            .retain(|e| e.stamp_ns >= from_ns && e.stamp_ns <= to_ns);
    }

    /// Put frames on the joint clock (seconds since `start_ns`) in time order.
    pub(crate) fn set_clock(&mut self, start_ns: u64) {
        for e in self.entries.iter_mut() {
            // In integers first: nanosecond stamps near 1.7e18 lose 256 ns as f64.
            e.time = (e.stamp_ns as i128 - start_ns as i128) as f64 * 1e-9;
        }
        self.entries.sort_by(|a, b| a.time.total_cmp(&b.time));
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
    /// The most bytes of decoded frames the cache will hold, and what it holds now.
    pub fn cache_use(&self) -> (usize, usize) {
        let c = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        (c.budget, c.bytes)
    }
    /// Stamp of frame `i` (nanoseconds, as the message has it).
    pub fn stamp(&self, i: usize) -> u64 {
        self.entries[i].stamp_ns
    }
    /// Time of frame `i`, seconds since the first joint sample.
    pub fn time(&self, i: usize) -> f64 {
        self.entries[i].time
    }

    /// The index of the latest frame at or before time `t` (the first frame before it).
    pub fn index_at(&self, t: f64) -> Option<usize> {
        if self.entries.is_empty() {
            return None;
        }
        let i = self.entries.partition_point(|e| e.time <= t);
        Some(i.saturating_sub(1))
    }

    /// Decode frame `i` (or take it from the cache).
    pub fn frame(&self, i: usize) -> Result<std::sync::Arc<Frame>> {
        let e = *self
            .entries
            .get(i)
            .with_context(|| format!("no image {i}: the log has {}", self.entries.len()))?;
        let mut cache = self.cache.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(pos) = cache.frames.iter().position(|(k, _)| *k == i) {
            let hit = cache.frames.remove(pos);
            let f = hit.1.clone();
            cache.frames.push(hit);
            return Ok(f);
        }
        let mut frame = match e.at {
            FrameAt::Message { at, compressed } => {
                let payload = self.log.message(at, &mut cache.chunk)?;
                if compressed {
                    let m: ros::CompressedImage =
                        ros::decode(&payload, ros::COMPRESSED_IMAGE).map_err(anyhow::Error::msg)?;
                    Frame::from_compressed(&m, e.stamp_ns)?
                } else {
                    let m: ros::Image =
                        ros::decode(&payload, ros::IMAGE).map_err(anyhow::Error::msg)?;
                    Frame::from_raw(&m, e.stamp_ns)?
                }
            }
            FrameAt::Video(v) => self.video_frame(v)?,
        };
        frame.stamp_ns = e.stamp_ns;
        frame.time = e.time;
        let frame = std::sync::Arc::new(frame);
        cache.bytes += frame.rgb.len();
        cache.frames.push((i, frame.clone()));
        while cache.bytes > cache.budget && cache.frames.len() > 1 {
            let (_, old) = cache.frames.remove(0);
            cache.bytes -= old.rgb.len();
        }
        Ok(frame)
    }

    #[cfg(feature = "video")]
    fn video_frame(&self, i: usize) -> Result<Frame> {
        let video = self
            .video
            .as_ref()
            .context("a video frame in a store without a video")?;
        let p = video.frame(i)?;
        Ok(Frame {
            stamp_ns: 0,
            time: p.time,
            width: p.width,
            height: p.height,
            rgb: p.rgb,
        })
    }

    #[cfg(not(feature = "video"))]
    fn video_frame(&self, _: usize) -> Result<Frame> {
        bail!("this build of Funnel decodes no video (feature `video`)")
    }

    /// The video the frames come from, if they are a video's.
    #[cfg(feature = "video")]
    pub fn video(&self) -> Option<&super::video::VideoStream> {
        self.video.as_deref()
    }

    /// The latest frame at or before time `t`, decoded.
    pub fn at(&self, t: f64) -> Option<Result<std::sync::Arc<Frame>>> {
        self.index_at(t).map(|i| self.frame(i))
    }
}
