//! A camera's MP4 video (as LeRobot keeps every camera: AV1 by default, H.264 in older
//! datasets) read as frames: the file's index read once (the track's samples, their
//! display times, which are keyframes), a frame decoded on demand from the keyframe
//! before it, and the decoder kept where it stopped so that stepping forward costs one
//! sample. Sizes in the file are bounded before they are trusted: the sample table
//! against the file's size, each sample's bytes against the file, the picture against the
//! track's declared size.

mod codec;

use anyhow::{anyhow, bail, Context, Result};
use codec::Decode;
use std::collections::BTreeSet;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Most samples a track may list (a day of video at 100 fps).
const MAX_SAMPLES: u64 = 10_000_000;
/// Largest encoded sample read.
const MAX_SAMPLE_BYTES: u64 = 64 << 20;
/// Largest picture decoded (8K).
const MAX_PIXELS: u64 = 7680 * 4320;
/// Most samples decoded for one frame: a seek far into a very long group of pictures (or
/// a damaged keyframe table) is refused rather than decoded for minutes. Stepping forward
/// decodes one sample a frame, whatever the group's length.
const MAX_DECODED_PER_FRAME: usize = 1024;
/// Largest `moov` box read to check the sample table before the demuxer reads it.
const MAX_MOOV_BYTES: u64 = 512 << 20;

/// One decoded frame as rgb8 rows, at its display time (seconds from the file's start).
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    pub time: f64,
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Codec {
    Av1,
    H264,
    /// A codec Funnel does not decode, by its MP4 codec string.
    Other(String),
}

impl Codec {
    pub fn name(&self) -> String {
        match self {
            Codec::Av1 => "AV1".into(),
            Codec::H264 => "H.264".into(),
            Codec::Other(s) => s.clone(),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    offset: u64,
    size: u64,
    /// Display time in the track's units.
    pts: i64,
    sync: bool,
}

/// One video track of an MP4 file, ready to be decoded frame by frame.
pub struct VideoStream {
    pub path: PathBuf,
    pub codec: Codec,
    pub width: u32,
    pub height: u32,
    timescale: u64,
    /// Decode order.
    samples: Vec<Sample>,
    /// Sample indices in display order.
    by_time: Vec<usize>,
    /// The keyframes' sample indices, in decode order (the first is sample 0).
    keys: Vec<usize>,
    /// H.264: the NAL length size and the parameter sets, from the track's avcC.
    avcc: Option<(usize, Vec<Vec<u8>>)>,
    playing: Mutex<Option<Playing>>,
}

impl std::fmt::Debug for VideoStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "VideoStream({}, {} {}x{}, {} frames)",
            self.path.display(),
            self.codec.name(),
            self.width,
            self.height,
            self.samples.len()
        )
    }
}

/// A decoder part-way through a run of samples from a keyframe.
struct Playing {
    decoder: Box<dyn Decode>,
    file: std::fs::File,
    /// The keyframe it started from, and the next sample to send (decode order).
    key: usize,
    next: usize,
    /// Display times sent but not yet out, to name what comes out in display order.
    pending: BTreeSet<i64>,
    /// The display time of the last picture out.
    shown: Option<i64>,
}

impl VideoStream {
    /// Read the index of the first video track of `path`.
    pub fn open(path: &Path) -> Result<VideoStream> {
        let name = path.display().to_string();
        let file_len = std::fs::metadata(path)
            .with_context(|| format!("cannot read {name}"))?
            .len();
        check_sample_table(path, file_len)
            .with_context(|| format!("{name}: not a readable MP4"))?;
        let file = std::fs::File::open(path).with_context(|| format!("cannot read {name}"))?;
        let mp4 =
            super::quiet::quietly(|| re_mp4::Mp4::read(std::io::BufReader::new(file), file_len))
                .map_err(|why| anyhow!("{name}: damaged MP4 ({why})"))?
                .map_err(|e| anyhow!("{name}: not a readable MP4 ({e})"))?;
        let track = mp4
            .tracks()
            .values()
            .find(|t| t.kind == Some(re_mp4::TrackKind::Video))
            .ok_or_else(|| anyhow!("{name}: the MP4 has no video track"))?;
        let contents = &track.trak(&mp4).mdia.minf.stbl.stsd.contents;
        let (codec, avcc) = match contents {
            re_mp4::StsdBoxContent::Av01(_) => (Codec::Av1, None),
            re_mp4::StsdBoxContent::Avc1(b) => (
                Codec::H264,
                Some((
                    (b.avcc.length_size_minus_one & 3) as usize + 1,
                    b.avcc
                        .sequence_parameter_sets
                        .iter()
                        .chain(&b.avcc.picture_parameter_sets)
                        .map(|n| n.bytes.clone())
                        .collect(),
                )),
            ),
            _ => (
                Codec::Other(
                    track
                        .codec_string(&mp4)
                        .unwrap_or_else(|| "an unknown codec".into()),
                ),
                None,
            ),
        };
        if track.timescale == 0 {
            bail!("{name}: the video track's timescale is 0");
        }
        if (track.width as u64) * (track.height as u64) > MAX_PIXELS {
            bail!(
                "{name}: the video is {}x{}; at most {MAX_PIXELS} pixels are decoded",
                track.width,
                track.height
            );
        }
        let mut samples = Vec::with_capacity(track.samples.len());
        for (i, s) in track.samples.iter().enumerate() {
            if s.size == 0
                || s.size > MAX_SAMPLE_BYTES
                || s.offset.saturating_add(s.size) > file_len
            {
                bail!(
                    "{name}: frame {i}'s data ({} bytes at byte {}) is not inside the file ({file_len} bytes)",
                    s.size,
                    s.offset
                );
            }
            samples.push(Sample {
                offset: s.offset,
                size: s.size,
                pts: s.composition_timestamp,
                sync: s.is_sync,
            });
        }
        if samples.is_empty() {
            bail!("{name}: the video track has no frames");
        }
        if !samples[0].sync {
            bail!("{name}: the video's first frame is not a keyframe");
        }
        let keys: Vec<usize> = (0..samples.len()).filter(|&i| samples[i].sync).collect();
        let mut by_time: Vec<usize> = (0..samples.len()).collect();
        by_time.sort_by_key(|&i| (samples[i].pts, i));
        Ok(VideoStream {
            path: path.to_path_buf(),
            codec,
            width: track.width as u32,
            height: track.height as u32,
            timescale: track.timescale,
            samples,
            by_time,
            keys,
            avcc,
            playing: Mutex::new(None),
        })
    }

    /// Frames in the track.
    pub fn len(&self) -> usize {
        self.samples.len()
    }
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Display time of frame `i` (display order), seconds from the file's start.
    pub fn time(&self, i: usize) -> f64 {
        self.samples[self.by_time[i]].pts as f64 / self.timescale as f64
    }

    /// Frames per second, from the frames' display times.
    pub fn fps(&self) -> f64 {
        let n = self.len();
        if n < 2 {
            return 0.0;
        }
        let span = self.time(n - 1) - self.time(0);
        if span > 0.0 {
            (n - 1) as f64 / span
        } else {
            0.0
        }
    }

    /// Keyframes in the track.
    pub fn keyframes(&self) -> usize {
        self.keys.len()
    }

    /// Whether this build decodes the stream's codec.
    pub fn decodable(&self) -> bool {
        !matches!(self.codec, Codec::Other(_))
    }

    /// One line for `info`: codec, size, rate and frames.
    pub fn describe(&self) -> String {
        format!(
            "{} {}x{}, {:.3} fps, {} frames ({} keyframes){}",
            self.codec.name(),
            self.width,
            self.height,
            self.fps(),
            self.len(),
            self.keyframes(),
            if self.decodable() {
                String::new()
            } else {
                " (Funnel decodes AV1 and H.264; this one is not decoded)".into()
            }
        )
    }

    /// Decode frame `i` (display order) as rgb8, from the keyframe before it or from where
    /// the decoder stopped, whichever is nearer.
    pub fn frame(&self, i: usize) -> Result<Picture> {
        let &sample_index = self.by_time.get(i).ok_or_else(|| {
            anyhow!(
                "{}: no frame {i} (it has {})",
                self.path.display(),
                self.len()
            )
        })?;
        let target = self.samples[sample_index].pts;
        // The last keyframe at or before the sample (sample 0 is one, checked at open).
        let key = self.keys[self.keys.partition_point(|&k| k <= sample_index) - 1];
        let mut guard = self.playing.lock().unwrap_or_else(|p| p.into_inner());
        let carry_on = guard
            .as_ref()
            .is_some_and(|p| p.key == key && p.shown.is_none_or(|s| s < target));
        if !carry_on {
            *guard = Some(self.start(key)?);
        }
        let playing = guard.as_mut().expect("started above");
        let got = super::quiet::quietly(|| self.play_to(playing, target))
            .map_err(|why| anyhow!("{}: the decoder stopped ({why})", self.path.display()))
            .and_then(|r| r);
        if got.is_err() {
            // A failed decoder is not resumed from.
            *guard = None;
        }
        let rgb = got?;
        Ok(Picture {
            time: self.time(i),
            width: rgb.1 as u32,
            height: rgb.2 as u32,
            rgb: rgb.0,
        })
    }

    fn start(&self, key: usize) -> Result<Playing> {
        let decoder: Box<dyn Decode> = match &self.codec {
            Codec::Av1 => Box::new(codec::Av1::new(self.width, self.height)?),
            Codec::H264 => {
                let (length_size, sets) = self.avcc.as_ref().expect("an avc1 track has its avcC");
                let sets: Vec<&[u8]> = sets.iter().map(|s| s.as_slice()).collect();
                Box::new(codec::H264::new(*length_size, &sets)?)
            }
            Codec::Other(c) => bail!(
                "{}: video in {c} is not decoded (Funnel decodes AV1 and H.264)",
                self.path.display()
            ),
        };
        let file = std::fs::File::open(&self.path)
            .with_context(|| format!("cannot read {}", self.path.display()))?;
        Ok(Playing {
            decoder,
            file,
            key,
            next: key,
            pending: BTreeSet::new(),
            shown: None,
        })
    }

    /// Send samples until the picture shown at `target` comes out; its rgb8 and size.
    fn play_to(&self, p: &mut Playing, target: i64) -> Result<(Vec<u8>, usize, usize)> {
        let name = self.path.display();
        let mut found: Option<(Vec<u8>, usize, usize)> = None;
        let (w_max, h_max) = (self.width.max(1) as usize, self.height.max(1) as usize);
        let Playing {
            decoder,
            file,
            next,
            pending,
            shown,
            ..
        } = p;
        // What comes out of the decoder for a sample: named by its display time, kept if
        // it is the one wanted.
        let take = |pending: &mut BTreeSet<i64>,
                    shown: &mut Option<i64>,
                    found: &mut Option<(Vec<u8>, usize, usize)>,
                    pts: Option<i64>,
                    yuv: &codec::Yuv|
         -> Result<()> {
            let pts = match pts.filter(|t| pending.contains(t)) {
                Some(t) => t,
                None => *pending.first().ok_or_else(|| {
                    anyhow!("the decoder gave more pictures than it was sent frames")
                })?,
            };
            pending.remove(&pts);
            *shown = Some(pts);
            if pts == target {
                if yuv.width > w_max || yuv.height > h_max {
                    bail!(
                        "a picture of {}x{} in a track declared {w_max}x{h_max}",
                        yuv.width,
                        yuv.height
                    );
                }
                *found = Some((yuv.to_rgb(), yuv.width, yuv.height));
            }
            Ok(())
        };
        let mut sent = 0usize;
        while found.is_none() {
            if sent >= MAX_DECODED_PER_FRAME {
                bail!(
                    "{name}: the frame at {:.3} s is more than {MAX_DECODED_PER_FRAME} frames after its keyframe; Funnel decodes at most that many to show one frame",
                    target as f64 / self.timescale as f64
                );
            }
            sent += 1;
            if *next >= self.samples.len() {
                decoder
                    .drain(&mut |pts, yuv| take(pending, shown, &mut found, pts, yuv))
                    .with_context(|| format!("{name}: the last frames"))?;
                break;
            }
            let s = self.samples[*next];
            let mut bytes = vec![0u8; s.size as usize];
            file.seek(SeekFrom::Start(s.offset))
                .and_then(|_| file.read_exact(&mut bytes))
                .with_context(|| format!("{name}: cannot read frame data at byte {}", s.offset))?;
            pending.insert(s.pts);
            *next += 1;
            decoder
                .send(bytes, s.pts, &mut |pts, yuv| {
                    take(pending, shown, &mut found, pts, yuv)
                })
                .with_context(|| {
                    format!(
                        "{name}: frame at {:.3} s",
                        s.pts as f64 / self.timescale as f64
                    )
                })?;
        }
        found.ok_or_else(|| {
            anyhow!(
                "{name}: the frame at {:.3} s did not come out of the decoder",
                target as f64 / self.timescale as f64
            )
        })
    }
}

/// Walk the MP4's boxes to every track's sample-size table and refuse a sample count the
/// file cannot hold, before the demuxer allocates for it.
fn check_sample_table(path: &Path, file_len: u64) -> Result<()> {
    let mut f = std::fs::File::open(path)?;
    let mut at = 0u64;
    while at + 8 <= file_len {
        let (kind, size, header) = read_box_header(&mut f, at, file_len)?;
        if &kind == b"moov" {
            let body = size - header;
            if body > MAX_MOOV_BYTES {
                bail!("its moov box is {body} bytes; at most {MAX_MOOV_BYTES} are read");
            }
            let mut moov = vec![0u8; body as usize];
            f.seek(SeekFrom::Start(at + header))?;
            f.read_exact(&mut moov)?;
            return check_boxes(&moov, file_len, 0);
        }
        at += size;
    }
    bail!("no moov box (the file's index)")
}

fn read_box_header(f: &mut std::fs::File, at: u64, end: u64) -> Result<([u8; 4], u64, u64)> {
    let mut h = [0u8; 16];
    f.seek(SeekFrom::Start(at))?;
    let n = f.read(&mut h)?;
    box_header(&h[..n], at, end)
}

/// A box's type, size and header size from the bytes at `at`, its size checked to fit
/// inside `end`.
fn box_header(h: &[u8], at: u64, end: u64) -> Result<([u8; 4], u64, u64)> {
    if h.len() < 8 {
        bail!("a box header is cut off at byte {at}");
    }
    let mut kind = [0u8; 4];
    kind.copy_from_slice(&h[4..8]);
    let (size, header) = match u32::from_be_bytes(h[..4].try_into().expect("4 bytes")) {
        0 => (end - at, 8),
        1 => {
            if h.len() < 16 {
                bail!("a box header is cut off at byte {at}");
            }
            (
                u64::from_be_bytes(h[8..16].try_into().expect("8 bytes")),
                16,
            )
        }
        s => (s as u64, 8),
    };
    if size < header || size > end - at {
        bail!(
            "box '{}' at byte {at} declares {size} bytes, past the end ({end})",
            String::from_utf8_lossy(&kind)
        );
    }
    Ok((kind, size, header))
}

fn check_boxes(data: &[u8], file_len: u64, depth: usize) -> Result<()> {
    if depth > 8 {
        bail!("boxes nested more than 8 deep");
    }
    let mut at = 0usize;
    while at + 8 <= data.len() {
        let (kind, size, header) = box_header(&data[at..], at as u64, data.len() as u64)?;
        let body = &data[at + header as usize..at + size as usize];
        match &kind {
            b"trak" | b"mdia" | b"minf" | b"stbl" => check_boxes(body, file_len, depth + 1)?,
            b"stsz" | b"stz2" if body.len() >= 12 => {
                let count = u32::from_be_bytes(body[8..12].try_into().expect("4 bytes")) as u64;
                if count > MAX_SAMPLES || count > file_len {
                    bail!(
                        "its sample table lists {count} frames, more than a file of {file_len} bytes holds (at most {MAX_SAMPLES})"
                    );
                }
            }
            _ => {}
        }
        at += size as usize;
    }
    Ok(())
}

/// Everything Funnel does with an MP4, for fuzzing: `bytes` written to `scratch`, opened,
/// described, and its first, middle and last frames decoded. Whatever the bytes, this
/// returns (errors are expected) and never panics.
pub fn exercise(bytes: &[u8], scratch: &Path) {
    if std::fs::write(scratch, bytes).is_err() {
        return;
    }
    if let Ok(v) = VideoStream::open(scratch) {
        let _ = v.describe();
        let n = v.len();
        for i in [0, n / 2, n.saturating_sub(1)] {
            let _ = v.frame(i);
        }
    }
    let _ = std::fs::remove_file(scratch);
}
