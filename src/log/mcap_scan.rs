//! One linear pass over MCAP files. A linear scan works on every file the format allows
//! (unchunked, no summary, summaries that omit schemas), reads chunks one at a time from
//! a memory map so memory stays bounded, and checks chunk CRCs.

use anyhow::{anyhow, bail, Context, Result};
use mcap::records::{MessageHeader, Record};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Default)]
pub struct ChannelMeta {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub schema_id: u16,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema_data: Vec<u8>,
}

impl ChannelMeta {
    fn new(ch: &mcap::records::Channel, schema_name: String, schema_encoding: String, schema_data: Vec<u8>) -> Self {
        ChannelMeta {
            id: ch.id,
            topic: ch.topic.clone(),
            message_encoding: ch.message_encoding.clone(),
            schema_id: ch.schema_id,
            schema_name,
            schema_encoding,
            schema_data,
        }
    }
}

/// Per-topic statistics gathered while scanning.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ChannelStats {
    pub topic: String,
    pub schema: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub count: u64,
    pub first_ns: Option<u64>,
    pub last_ns: Option<u64>,
    /// Channel ids (per file) carrying this topic.
    #[serde(skip)]
    pub ids: Vec<(usize, u16)>,
}

impl ChannelStats {
    /// Mean message rate over the channel's own span.
    pub fn rate_hz(&self) -> Option<f64> {
        match (self.first_ns, self.last_ns) {
            (Some(a), Some(b)) if b > a && self.count > 1 => {
                Some((self.count - 1) as f64 / ((b - a) as f64 * 1e-9))
            }
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct Catalogue {
    pub files: Vec<PathBuf>,
    pub profile: String,
    pub library: String,
    /// Keyed by topic, in topic order.
    pub channels: BTreeMap<String, ChannelStats>,
    pub schemas: usize,
    pub attachments: u64,
    pub metadata: u64,
    pub messages: u64,
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
}

/// The MCAP files of a log: the file itself, or a rosbag2 folder's files in the order its
/// `metadata.yaml` lists them.
pub fn log_files(path: &Path) -> Result<Vec<PathBuf>> {
    let meta = std::fs::metadata(path).with_context(|| format!("cannot open {}", path.display()))?;
    if !meta.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let yaml = path.join("metadata.yaml");
    let mut files = Vec::new();
    if let Ok(text) = std::fs::read_to_string(&yaml) {
        // The list under `relative_file_paths:` is all Funnel needs from rosbag2's metadata.
        let mut in_list = false;
        for line in text.lines() {
            let trimmed = line.trim();
            if trimmed.starts_with("relative_file_paths:") {
                in_list = true;
                continue;
            }
            if in_list {
                if let Some(item) = trimmed.strip_prefix("- ") {
                    files.push(path.join(item.trim().trim_matches(|c| c == '"' || c == '\'')));
                } else {
                    in_list = false;
                }
            }
        }
        if files.is_empty() {
            bail!("{}: no relative_file_paths listed", yaml.display());
        }
        for f in &files {
            if !f.exists() {
                bail!("{} lists {}, which does not exist", yaml.display(), f.display());
            }
        }
    } else {
        let mut found: Vec<PathBuf> = std::fs::read_dir(path)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
            .collect();
        found.sort();
        if found.is_empty() {
            bail!("{} is a folder with neither metadata.yaml nor .mcap files", path.display());
        }
        files = found;
    }
    Ok(files)
}

/// The bytes of a log's files: memory maps, or bytes already in memory.
pub struct LogData {
    pub files: Vec<(PathBuf, Bytes)>,
}

pub enum Bytes {
    Map(memmap2::Mmap),
    Owned(Vec<u8>),
}

impl std::ops::Deref for Bytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            Bytes::Map(m) => m,
            Bytes::Owned(v) => v,
        }
    }
}

impl LogData {
    /// Map the MCAP file, or every file of a rosbag2 folder.
    pub fn open(path: &Path) -> Result<Self> {
        let files = log_files(path)?;
        let files = files.into_iter().map(|f| map_file(&f).map(|m| (f, Bytes::Map(m)))).collect::<Result<_>>()?;
        Ok(LogData { files })
    }

    /// One MCAP file already in memory, known by `name` in messages.
    pub fn from_bytes(name: &Path, bytes: Vec<u8>) -> Result<Self> {
        check_magic(name, &bytes)?;
        Ok(LogData { files: vec![(name.to_path_buf(), Bytes::Owned(bytes))] })
    }
}

fn check_magic(path: &Path, data: &[u8]) -> Result<()> {
    if data.len() < 8 || &data[..8] != mcap::MAGIC {
        bail!("{} is not an MCAP file (it does not start with the MCAP magic bytes)", path.display());
    }
    Ok(())
}

fn map_file(path: &Path) -> Result<memmap2::Mmap> {
    let file = std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    // Safety: the map is read-only and Funnel never writes logs it is reading.
    let map = unsafe { memmap2::Mmap::map(&file) }
        .with_context(|| format!("cannot map {}", path.display()))?;
    check_magic(path, &map)?;
    Ok(map)
}

/// The most a chunk may declare as its uncompressed size, whatever the file's size: a
/// damaged size field must never reach the decompressor, which allocates it up front
/// (an allocation failure aborts the process; it cannot be caught).
pub const MAX_CHUNK_BYTES: usize = 4 << 30;

/// Records of one memory-mapped MCAP file in file order, chunks unpacked, chunk CRCs
/// checked, and every declared length (chunk sizes included) checked against a limit
/// before anything is allocated for it; errors say where in the file they arose.
pub struct Records<'a> {
    data: &'a [u8],
    offset: usize,
    reader: mcap::sans_io::LinearReader,
    limit: usize,
}

impl<'a> Records<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        // A chunk can expand beyond the file (compression), but not without bound.
        let limit = data.len().saturating_mul(64).clamp(64 << 20, MAX_CHUNK_BYTES);
        let reader = mcap::sans_io::LinearReader::new_with_options(
            mcap::sans_io::LinearReaderOptions::default()
                .with_record_length_limit(limit)
                .with_validate_chunk_crcs(true),
        );
        Records { data, offset: 0, reader, limit }
    }

    pub fn next_record(&mut self) -> Result<Option<Record<'static>>> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(mcap::sans_io::LinearReadEvent::ReadRequest(need)) => {
                    let len = need.min(self.data.len() - self.offset);
                    self.reader.insert(len).copy_from_slice(&self.data[self.offset..self.offset + len]);
                    self.reader.notify_read(len);
                    self.offset += len;
                }
                Ok(mcap::sans_io::LinearReadEvent::Record { data, opcode }) => {
                    return match mcap::parse_record(opcode, data) {
                        Ok(r) => Ok(Some(r.into_owned())),
                        Err(e) => Err(self.damaged(e)),
                    };
                }
                Err(e) => return Err(self.damaged(e)),
            }
        }
        Ok(None)
    }

    fn damaged(&self, e: mcap::McapError) -> anyhow::Error {
        match e {
            mcap::McapError::ChunkTooLarge(n) => anyhow!(
                "damaged MCAP data before byte {}: a record or chunk declares {n} bytes, more than this file can hold \
                 (limit {} bytes)",
                self.offset,
                self.limit
            ),
            e => anyhow!("damaged or truncated MCAP data before byte {} of {}: {e}", self.offset, self.data.len()),
        }
    }
}

/// Scan every file of a log, calling `on_message` for each message (in file order) with
/// its channel. `want` is asked once per channel whether its messages are needed, so that
/// unneeded payloads are never handed out.
pub fn scan(
    log: &LogData,
    mut want: impl FnMut(&ChannelMeta) -> bool,
    mut on_message: impl FnMut(&ChannelMeta, &MessageHeader, &[u8]) -> Result<()>,
) -> Result<Catalogue> {
    let mut cat = Catalogue { files: log.files.iter().map(|f| f.0.clone()).collect(), ..Default::default() };
    for (file_index, (file, data)) in log.files.iter().enumerate() {
        scan_file(data, file_index, &mut cat, &mut want, &mut on_message)
            .with_context(|| format!("reading {}", file.display()))?;
    }
    Ok(cat)
}

/// The catalogue from the files' summary sections alone, without reading the data: the
/// channels and message counts that choosing roles needs. `None` when a file has no
/// summary with statistics (or one the reader rejects); then scan instead.
pub fn catalogue_from_summaries(log: &LogData) -> Result<Option<Catalogue>> {
    let mut cat = Catalogue { files: log.files.iter().map(|f| f.0.clone()).collect(), ..Default::default() };
    for (file_index, (_, map)) in log.files.iter().enumerate() {
        let summary = match mcap::Summary::read(&map) {
            Ok(Some(s)) => s,
            _ => return Ok(None),
        };
        let Some(stats) = &summary.stats else { return Ok(None) };
        let mut ids: Vec<&u16> = summary.channels.keys().collect();
        ids.sort();
        for id in ids {
            let ch = &summary.channels[id];
            let (name, encoding, data) = ch
                .schema
                .as_ref()
                .map(|s| (s.name.clone(), s.encoding.clone(), s.data.to_vec()))
                .unwrap_or_default();
            let meta = ChannelMeta {
                id: ch.id,
                topic: ch.topic.clone(),
                message_encoding: ch.message_encoding.clone(),
                schema_id: ch.schema.as_ref().map_or(0, |s| s.id),
                schema_name: name,
                schema_encoding: encoding,
                schema_data: data,
            };
            register(&mut cat, file_index, &meta);
            let count = stats.channel_message_counts.get(id).copied().unwrap_or(0);
            cat.channels.get_mut(&ch.topic).expect("registered").count += count;
        }
        cat.messages += stats.message_count;
        cat.schemas += summary.schemas.len();
    }
    Ok(Some(cat))
}

fn scan_file(
    map: &[u8],
    file_index: usize,
    cat: &mut Catalogue,
    want: &mut impl FnMut(&ChannelMeta) -> bool,
    on_message: &mut impl FnMut(&ChannelMeta, &MessageHeader, &[u8]) -> Result<()>,
) -> Result<()> {
    let mut records = Records::new(map);
    let mut schemas: HashMap<u16, (String, String, Vec<u8>)> = HashMap::new();
    let mut raw_channels: HashMap<u16, mcap::records::Channel> = HashMap::new();
    // Resolved lazily: a channel's schema may only be found later (in the summary).
    let mut channels: HashMap<u16, (ChannelMeta, bool)> = HashMap::new();
    let mut seen_attachment_offsets = 0u64;
    while let Some(record) = records.next_record()? {
        match record {
            Record::Header(h) => {
                cat.profile = h.profile;
                cat.library = h.library;
            }
            Record::Schema { header, data } => {
                if header.id == 0 {
                    bail!("schema '{}' has the reserved id 0", header.name);
                }
                schemas
                    .entry(header.id)
                    .or_insert((header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(ch) => {
                raw_channels.entry(ch.id).or_insert(ch);
            }
            Record::Message { header, data } => {
                let entry = match channels.get(&header.channel_id) {
                    Some(e) => e,
                    None => {
                        let ch = raw_channels.get(&header.channel_id).ok_or_else(|| {
                            anyhow!(
                                "message (sequence {}) on channel id {} that no Channel record defines",
                                header.sequence,
                                header.channel_id
                            )
                        })?;
                        let (schema_name, schema_encoding, schema_data) = if ch.schema_id == 0 {
                            (String::new(), String::new(), Vec::new())
                        } else {
                            schemas.get(&ch.schema_id).cloned().ok_or_else(|| {
                                anyhow!(
                                    "channel '{}' names schema id {}, which is not defined before its messages",
                                    ch.topic,
                                    ch.schema_id
                                )
                            })?
                        };
                        let meta = ChannelMeta::new(ch, schema_name, schema_encoding, schema_data);
                        let wanted = want(&meta);
                        register(cat, file_index, &meta);
                        channels.insert(header.channel_id, (meta, wanted));
                        &channels[&header.channel_id]
                    }
                };
                let (meta, wanted) = entry;
                let stats = cat.channels.get_mut(&meta.topic).expect("registered");
                stats.count += 1;
                stats.first_ns = Some(stats.first_ns.map_or(header.log_time, |t| t.min(header.log_time)));
                stats.last_ns = Some(stats.last_ns.map_or(header.log_time, |t| t.max(header.log_time)));
                cat.messages += 1;
                cat.start_ns = Some(cat.start_ns.map_or(header.log_time, |t| t.min(header.log_time)));
                cat.end_ns = Some(cat.end_ns.map_or(header.log_time, |t| t.max(header.log_time)));
                if *wanted {
                    on_message(meta, &header, &data)
                        .with_context(|| format!("message at log time {} ns on {}", header.log_time, meta.topic))?;
                }
            }
            Record::Attachment { .. } => seen_attachment_offsets += 1,
            Record::Metadata(_) => cat.metadata += 1,
            _ => {}
        }
    }
    cat.attachments += seen_attachment_offsets;
    cat.schemas += schemas.len();
    // Channels with no messages still belong in the catalogue.
    let mut silent: Vec<_> = raw_channels.values().filter(|c| !channels.contains_key(&c.id)).collect();
    silent.sort_by_key(|c| c.id);
    for ch in silent {
        let (schema_name, schema_encoding) = schemas
            .get(&ch.schema_id)
            .map(|s| (s.0.clone(), s.1.clone()))
            .unwrap_or_default();
        register(cat, file_index, &ChannelMeta::new(ch, schema_name, schema_encoding, vec![]));
    }
    Ok(())
}

fn register(cat: &mut Catalogue, file_index: usize, meta: &ChannelMeta) {
    let stats = cat.channels.entry(meta.topic.clone()).or_insert_with(|| ChannelStats {
        topic: meta.topic.clone(),
        schema: meta.schema_name.clone(),
        schema_encoding: meta.schema_encoding.clone(),
        message_encoding: meta.message_encoding.clone(),
        ..Default::default()
    });
    stats.ids.push((file_index, meta.id));
}
