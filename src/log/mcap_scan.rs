//! One linear pass over MCAP files. A linear scan works on every file the format allows
//! (unchunked, no summary, summaries that omit schemas), reads chunks one at a time from
//! a memory map so memory stays bounded, and checks chunk CRCs.

pub use super::catalogue::{register, Catalogue, ChannelMeta, ChannelStats, MessageAt};
use super::mcap_records::{self, Rec};
use anyhow::{anyhow, bail, Context, Result};
use mcap::records::MessageHeader;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// How a log's files store their messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StorageKind {
    Mcap,
    /// rosbag2's sqlite3 storage: `.db3` files.
    Sqlite3,
}

/// The files of a log and how they are stored, with what a rosbag2 folder's
/// `metadata.yaml` says of compression.
#[derive(Debug, Clone)]
pub struct LogLayout {
    pub files: Vec<PathBuf>,
    pub storage: StorageKind,
    pub message_compression: super::sqlite_bag::MessageCompression,
}

/// The files of a log: the file itself, or a rosbag2 folder's files in the order its
/// `metadata.yaml` lists them.
pub fn log_files(path: &Path) -> Result<Vec<PathBuf>> {
    Ok(log_layout(path)?.files)
}

/// [`log_files`], and how they are stored: MCAP, or sqlite3 (by the files' first bytes).
pub fn log_layout(path: &Path) -> Result<LogLayout> {
    use super::sqlite_bag::MessageCompression;
    let meta = std::fs::metadata(path).map_err(|source| super::LogError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    if !meta.is_dir() {
        let storage = storage_of(path)?;
        return Ok(LogLayout {
            files: vec![path.to_path_buf()],
            storage,
            message_compression: MessageCompression::None,
        });
    }
    let yaml = path.join("metadata.yaml");
    let mut files = Vec::new();
    let mut compression = MessageCompression::None;
    if let Ok(text) = std::fs::read_to_string(&yaml) {
        let field = |name: &str| {
            text.lines()
                .filter_map(|l| l.trim().strip_prefix(name))
                .map(|v| v.trim().trim_matches(|c| c == '"' || c == '\''))
                .next()
                .unwrap_or("")
                .to_string()
        };
        let (mode, format) = (field("compression_mode:"), field("compression_format:"));
        match (mode.to_ascii_uppercase().as_str(), format.as_str()) {
            ("" | "NONE", _) => {}
            ("MESSAGE", "zstd") => compression = MessageCompression::Zstd,
            ("FILE", _) => {
                return Err(super::LogError::CompressedBag {
                    metadata: yaml.clone(),
                    how: format!("each file is compressed with {format}"),
                }
                .into())
            }
            (mode, format) => {
                return Err(super::LogError::CompressedBag {
                    metadata: yaml.clone(),
                    how: format!("compression mode {mode} with format '{format}' (Funnel reads zstd per message)"),
                }
                .into())
            }
        }
        // The list under `relative_file_paths:` names the files in order.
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
                return Err(super::LogError::MissingBagFile {
                    metadata: yaml.clone(),
                    file: f.clone(),
                }
                .into());
            }
        }
    } else {
        let mut found: Vec<PathBuf> = std::fs::read_dir(path)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "mcap" || e == "db3"))
            .collect();
        found.sort();
        if found.is_empty() {
            return Err(super::LogError::EmptyFolder {
                path: path.to_path_buf(),
            }
            .into());
        }
        files = found;
    }
    let storage = storage_of(&files[0])?;
    for f in &files[1..] {
        if storage_of(f)? != storage {
            bail!(
                "{}: the bag mixes MCAP and sqlite3 files ({} is not like {})",
                path.display(),
                f.display(),
                files[0].display()
            );
        }
    }
    Ok(LogLayout {
        files,
        storage,
        message_compression: compression,
    })
}

/// MCAP or sqlite3, by a file's first bytes (a file too short for either is taken for MCAP,
/// whose reader then says what is wrong).
fn storage_of(path: &Path) -> Result<StorageKind> {
    use std::io::Read;
    let mut head = [0u8; 16];
    let mut file = std::fs::File::open(path).map_err(|source| super::LogError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let mut got = 0;
    while got < head.len() {
        match file.read(&mut head[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(source) => {
                return Err(super::LogError::Open {
                    path: path.to_path_buf(),
                    source,
                }
                .into())
            }
        }
    }
    Ok(if super::sqlite_bag::is_sqlite(&head[..got]) {
        StorageKind::Sqlite3
    } else {
        StorageKind::Mcap
    })
}

/// The bytes of a log's files: memory maps, or bytes already in memory.
pub struct LogData {
    pub files: Vec<(PathBuf, Bytes)>,
    /// The files are still being written: each holds whole records
    /// ([`mcap_records::complete_prefix`]) and may not have reached its footer.
    pub open_ended: bool,
    /// The databases of a sqlite3 bag (one per file), or none for MCAP.
    pub sqlite: Vec<super::sqlite_bag::BagFile>,
}

pub enum Bytes {
    Map(memmap2::Mmap),
    Owned(Vec<u8>),
}

impl Bytes {
    /// Let the pages of `range` go from memory (they are read again from the file if
    /// touched); nothing for bytes owned in memory.
    pub fn release(&self, range: std::ops::Range<usize>) {
        if let Bytes::Map(m) = self {
            let page = 4096;
            let start = range.start / page * page;
            let len = range.end.saturating_sub(start) / page * page;
            if len > 0 {
                // SAFETY: a private read-only file mapping; dropped pages are reloaded from
                // the file on the next access, and Funnel never writes a log it reads.
                let _ = unsafe {
                    m.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start, len)
                };
            }
        }
    }
}

impl Bytes {
    /// Ask the kernel to start reading `range` from the file now, so a pass over it
    /// does not wait for each page as it comes to it.
    pub fn prefetch(&self, range: std::ops::Range<usize>) {
        if let Bytes::Map(m) = self {
            let page = 4096;
            let start = range.start / page * page;
            let end = range.end.min(m.len());
            if end > start {
                let _ = m.advise_range(memmap2::Advice::WillNeed, start, end - start);
            }
        }
    }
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
        let layout = log_layout(path)?;
        let sqlite = match layout.storage {
            StorageKind::Mcap => Vec::new(),
            StorageKind::Sqlite3 => layout
                .files
                .iter()
                .map(|f| super::sqlite_bag::BagFile::open(f, layout.message_compression))
                .collect::<Result<_>>()?,
        };
        let files = layout
            .files
            .into_iter()
            .map(|f| map_file(&f, layout.storage).map(|m| (f, Bytes::Map(m))))
            .collect::<Result<_>>()?;
        Ok(LogData {
            files,
            open_ended: false,
            sqlite,
        })
    }

    /// The log is a rosbag2 sqlite3 bag.
    pub fn is_sqlite(&self) -> bool {
        !self.sqlite.is_empty()
    }

    /// The whole records of files still being written, already in memory (see
    /// [`super::growing`]).
    pub fn growing(files: Vec<(PathBuf, Vec<u8>)>) -> Result<Self> {
        for (name, bytes) in &files {
            if super::sqlite_bag::is_sqlite(bytes) {
                bail!(
                    "{} is a rosbag2 sqlite3 database: following reads MCAP recordings as they are written; read the finished bag without following",
                    name.display()
                );
            }
            check_magic(name, bytes)?;
        }
        Ok(LogData {
            files: files
                .into_iter()
                .map(|(name, bytes)| (name, Bytes::Owned(bytes)))
                .collect(),
            open_ended: true,
            sqlite: Vec::new(),
        })
    }

    /// One MCAP file already in memory, known by `name` in messages.
    pub fn from_bytes(name: &Path, bytes: Vec<u8>) -> Result<Self> {
        check_magic(name, &bytes)?;
        Ok(LogData {
            files: vec![(name.to_path_buf(), Bytes::Owned(bytes))],
            open_ended: false,
            sqlite: Vec::new(),
        })
    }
}

fn check_magic(path: &Path, data: &[u8]) -> Result<()> {
    if data.len() < 8 || &data[..8] != mcap::MAGIC {
        return Err(super::LogError::NotMcap {
            path: path.to_path_buf(),
        }
        .into());
    }
    Ok(())
}

fn map_file(path: &Path, storage: StorageKind) -> Result<memmap2::Mmap> {
    let file = std::fs::File::open(path).map_err(|source| super::LogError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    // Safety: the map is read-only and Funnel never writes logs it is reading.
    let map = unsafe { memmap2::Mmap::map(&file) }
        .with_context(|| format!("cannot map {}", path.display()))?;
    if storage == StorageKind::Mcap {
        check_magic(path, &map)?;
    }
    Ok(map)
}

/// Scan every file of a log, calling `on_message` for each message (in file order) with
/// its channel. `want` is asked once per channel whether its messages are needed, so that
/// unneeded payloads are never handed out.
pub fn scan(
    log: &LogData,
    want: impl FnMut(&ChannelMeta) -> bool,
    on_message: impl FnMut(&ChannelMeta, &MessageHeader, &[u8], MessageAt) -> Result<()>,
) -> Result<Catalogue> {
    scan_with_progress(log, want, on_message, &Progress::none())
}

/// Reports how far a long read has come: (bytes done, bytes in all).
#[derive(Clone)]
pub struct Progress(pub Option<std::sync::Arc<dyn Fn(u64, u64) + Send + Sync>>);

impl Progress {
    pub fn none() -> Self {
        Progress(None)
    }
    fn report(&self, done: u64, total: u64) {
        if let Some(f) = &self.0 {
            f(done, total);
        }
    }
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "Progress(on)"
        } else {
            "Progress(off)"
        })
    }
}

impl Default for Progress {
    fn default() -> Self {
        Progress::none()
    }
}

/// [`scan`], calling `progress` as the files are read.
pub fn scan_with_progress(
    log: &LogData,
    mut want: impl FnMut(&ChannelMeta) -> bool,
    mut on_message: impl FnMut(&ChannelMeta, &MessageHeader, &[u8], MessageAt) -> Result<()>,
    progress: &Progress,
) -> Result<Catalogue> {
    let mut cat = Catalogue {
        files: log.files.iter().map(|f| f.0.clone()).collect(),
        ..Default::default()
    };
    let total: u64 = log.files.iter().map(|f| f.1.len() as u64).sum();
    let mut before = 0u64;
    if log.is_sqlite() {
        for (file_index, (db, (_, data))) in log.sqlite.iter().zip(&log.files).enumerate() {
            let len = data.len() as u64;
            let report = |share: f64| progress.report(before + (share * len as f64) as u64, total);
            db.scan(file_index, &mut cat, &mut want, &mut on_message, &report)?;
            before += len;
        }
        progress.report(total, total);
        return Ok(cat);
    }
    for (file_index, (file, data)) in log.files.iter().enumerate() {
        let report = |done: usize| progress.report(before + done as u64, total);
        scan_file(
            data,
            log.open_ended,
            file_index,
            &mut cat,
            &mut want,
            &mut on_message,
            &report,
        )
        .with_context(|| format!("reading {}", file.display()))?;
        before += data.len() as u64;
    }
    progress.report(total, total);
    Ok(cat)
}

/// The catalogue from the files' summary sections alone, without reading the data: the
/// channels and message counts that choosing roles needs. `None` when a file has no
/// summary with statistics (or one the reader rejects); then scan instead.
pub fn catalogue_from_summaries(log: &LogData) -> Result<Option<Catalogue>> {
    let mut cat = Catalogue {
        files: log.files.iter().map(|f| f.0.clone()).collect(),
        ..Default::default()
    };
    if log.is_sqlite() {
        for (file_index, db) in log.sqlite.iter().enumerate() {
            db.catalogue(file_index, &mut cat)?;
        }
        return Ok(Some(cat));
    }
    for (file_index, (_, map)) in log.files.iter().enumerate() {
        let mut schemas: HashMap<u16, (String, String, Vec<u8>)> = HashMap::new();
        let mut channels: Vec<(u16, u16, String, String)> = Vec::new();
        let mut stats: Option<(u64, Vec<(u16, u64)>)> = None;
        let read = mcap_records::summary(map, |r| {
            match r {
                Rec::Schema {
                    id,
                    name,
                    encoding,
                    data,
                } => {
                    schemas.entry(id).or_insert((name, encoding, data.to_vec()));
                }
                Rec::Channel {
                    id,
                    schema_id,
                    topic,
                    message_encoding,
                } => channels.push((id, schema_id, topic, message_encoding)),
                Rec::Statistics {
                    message_count,
                    channel_message_counts,
                } => stats = Some((message_count, channel_message_counts)),
                _ => {}
            }
            Ok(())
        });
        // Anything short of a whole summary with statistics: scan instead.
        let (Ok(true), Some((message_count, counts))) = (read, stats) else {
            return Ok(None);
        };
        // The statistics are the file's word: a count no file of this size could hold
        // (a message record takes more than one byte) is not trusted; scan instead.
        let most = map.len() as u64;
        if message_count > most || counts.iter().any(|c| c.1 > most) {
            return Ok(None);
        }
        channels.sort_by_key(|c| c.0);
        channels.dedup_by_key(|c| c.0);
        for (id, schema_id, topic, message_encoding) in channels {
            let (name, encoding, data) = if schema_id == 0 {
                Default::default()
            } else {
                // A summary that repeats channels but not their schemas cannot name them.
                match schemas.get(&schema_id) {
                    Some(s) => s.clone(),
                    None => return Ok(None),
                }
            };
            let meta = ChannelMeta {
                id,
                topic: topic.clone(),
                message_encoding,
                schema_id,
                schema_name: name,
                schema_encoding: encoding,
                schema_data: data,
            };
            register(&mut cat, file_index, &meta);
            let count = counts
                .iter()
                .filter(|c| c.0 == id)
                .fold(0u64, |sum, c| sum.saturating_add(c.1));
            let channel = cat.channels.get_mut(&topic).expect("registered");
            channel.count = channel.count.saturating_add(count);
        }
        cat.messages = cat.messages.saturating_add(message_count);
        cat.schemas += schemas.len();
    }
    Ok(Some(cat))
}

impl LogData {
    /// The payload of a message found by an earlier scan; `cache` keeps the last chunk
    /// decompressed, so neighbouring messages cost one decompression.
    pub fn message(
        &self,
        at: MessageAt,
        cache: &mut Option<(usize, u64, std::sync::Arc<Vec<u8>>)>,
    ) -> Result<Vec<u8>> {
        if let Some(db) = self.sqlite.get(at.file) {
            return db.message(at);
        }
        let (path, data) = self
            .files
            .get(at.file)
            .ok_or_else(|| anyhow!("no file {} in this log", at.file))?;
        let need = at.location.offset + 9;
        let mut chunk_of = |offset: u64| -> Result<std::sync::Arc<Vec<u8>>> {
            if let Some((f, o, records)) = cache {
                // The cached prefix must reach the record's body (checked again below).
                if *f == at.file && *o == offset && records.len() as u64 >= need {
                    let len = u64::from_le_bytes(
                        records[need as usize - 8..need as usize]
                            .try_into()
                            .unwrap(),
                    );
                    if records.len() as u64 >= need + len {
                        return Ok(records.clone());
                    }
                }
            }
            let records = std::sync::Arc::new(mcap_records::chunk_prefix(
                data,
                offset,
                at.location.offset,
            )?);
            *cache = Some((at.file, offset, records.clone()));
            Ok(records)
        };
        let (_, payload) = mcap_records::message_at(data, at.location, &mut chunk_of)
            .with_context(|| format!("reading a message again from {}", path.display()))?;
        Ok(payload)
    }
}

fn scan_file(
    map: &Bytes,
    open_ended: bool,
    file_index: usize,
    cat: &mut Catalogue,
    want: &mut impl FnMut(&ChannelMeta) -> bool,
    on_message: &mut impl FnMut(&ChannelMeta, &MessageHeader, &[u8], MessageAt) -> Result<()>,
    report: &dyn Fn(usize),
) -> Result<()> {
    let mut walker = if open_ended {
        mcap_records::Walker::open_ended(map)?
    } else {
        mcap_records::Walker::new(map)?
    };
    let mut schemas: HashMap<u16, (String, String, Vec<u8>)> = HashMap::new();
    let mut raw_channels: HashMap<u16, (u16, String, String)> = HashMap::new();
    // Resolved lazily: a channel's schema may only be found later (in the summary).
    let mut channels: HashMap<u16, (ChannelMeta, bool)> = HashMap::new();
    let mut seen_attachment_offsets = 0u64;
    let mut since_release = 0usize;
    while walker
        .next(|rec, location| {
            match rec {
                Rec::Header { profile, library } => {
                    cat.profile = profile;
                    cat.library = library;
                }
                Rec::Schema { id, name, encoding, data } => {
                    if id == 0 {
                        bail!("schema '{name}' has the reserved id 0");
                    }
                    schemas.entry(id).or_insert((name, encoding, data.to_vec()));
                }
                Rec::Channel { id, schema_id, topic, message_encoding } => {
                    raw_channels.entry(id).or_insert((schema_id, topic, message_encoding));
                }
                Rec::Message { channel_id, sequence, log_time, publish_time, data } => {
                    let entry = match channels.get(&channel_id) {
                        Some(e) => e,
                        None => {
                            let (schema_id, topic, encoding) = raw_channels.get(&channel_id).ok_or_else(|| {
                                anyhow!("message (sequence {sequence}) on channel id {channel_id} that no Channel record defines")
                            })?;
                            let (schema_name, schema_encoding, schema_data) = if *schema_id == 0 {
                                (String::new(), String::new(), Vec::new())
                            } else {
                                schemas.get(schema_id).cloned().ok_or_else(|| {
                                    anyhow!("channel '{topic}' names schema id {schema_id}, which is not defined before its messages")
                                })?
                            };
                            let meta = ChannelMeta {
                                id: channel_id,
                                topic: topic.clone(),
                                message_encoding: encoding.clone(),
                                schema_id: *schema_id,
                                schema_name,
                                schema_encoding,
                                schema_data,
                            };
                            let wanted = want(&meta);
                            register(cat, file_index, &meta);
                            channels.insert(channel_id, (meta, wanted));
                            &channels[&channel_id]
                        }
                    };
                    let (meta, wanted) = entry;
                    cat.count_messages(&meta.topic, 1, log_time, log_time);
                    if *wanted {
                        let header = MessageHeader { channel_id, sequence, log_time, publish_time };
                        on_message(meta, &header, data, MessageAt { file: file_index, location })
                            .with_context(|| format!("message at log time {log_time} ns on {}", meta.topic))?;
                    }
                }
                Rec::Attachment => seen_attachment_offsets += 1,
                Rec::Metadata => cat.metadata += 1,
                _ => {}
            }
            Ok(())
        })?
        .is_some()
    {
        // Pages already read are let go as the scan moves on, so a long log read through
        // a memory map does not stay resident.
        let done = walker.take_consumed();
        since_release += done.len();
        if since_release > 32 << 20 {
            map.release(0..done.end);
            since_release = 0;
            report(done.end);
        }
    }
    cat.attachments += seen_attachment_offsets;
    cat.schemas += schemas.len();
    // Channels with no messages still belong in the catalogue.
    let mut silent: Vec<_> = raw_channels
        .iter()
        .filter(|(id, _)| !channels.contains_key(id))
        .collect();
    silent.sort_by_key(|c| *c.0);
    for (id, (schema_id, topic, message_encoding)) in silent {
        let (schema_name, schema_encoding) = schemas
            .get(schema_id)
            .map(|s| (s.0.clone(), s.1.clone()))
            .unwrap_or_default();
        let meta = ChannelMeta {
            id: *id,
            topic: topic.clone(),
            message_encoding: message_encoding.clone(),
            schema_id: *schema_id,
            schema_name,
            schema_encoding,
            schema_data: vec![],
        };
        register(cat, file_index, &meta);
    }
    Ok(())
}

/// SHA-256 of a log's bytes, every file of a rosbag2 folder in order: names the content a
/// run explained, wherever the file was moved.
pub fn content_hash(path: &Path) -> Result<String> {
    Ok(LogData::open(path)?.content_hash())
}

impl LogData {
    /// [`content_hash`] of bytes already mapped. Pages are let go as the hash passes them,
    /// so hashing a log larger than memory does not hold it all.
    pub fn content_hash(&self) -> String {
        use sha2::Digest;
        let mut h = sha2::Sha256::new();
        for (_, bytes) in &self.files {
            let step = 32 << 20;
            let mut at = 0;
            while at < bytes.len() {
                let end = (at + step).min(bytes.len());
                bytes.prefetch(end..end + step);
                h.update(&bytes[at..end]);
                bytes.release(at..end);
                at = end;
            }
        }
        format!("{:x}", h.finalize())
    }
}
