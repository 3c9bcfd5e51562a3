//! rosbag2's sqlite3 storage (the default before ROS 2 Iron, so most Humble bags): a
//! `.db3` file with a `topics` table (id, name, type, serialization_format, ...) and a
//! `messages` table (id, topic_id, timestamp, data = the CDR bytes). Read into the same
//! catalogue and message callbacks as an MCAP file, so everything after the scan is shared.
//!
//! A database is untrusted input like an MCAP file: it is opened read-only and immutable
//! (a bag on a read-only disk needs no journal or lock files), topic names and types are
//! bounded, every message's size is checked before its bytes are used, and zstd-compressed
//! messages are inflated to a bounded size. SQLite itself answers a damaged file with an
//! error (`database disk image is malformed`), never with a crash.

use super::catalogue::{register, Catalogue, ChannelMeta, MessageAt};
use super::mcap_records::Location;
use anyhow::{anyhow, bail, Context, Result};
use mcap::records::MessageHeader;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The first 16 bytes of every SQLite database file.
pub const MAGIC: &[u8; 16] = b"SQLite format 3\0";

/// The largest message Funnel takes from a bag, compressed or inflated.
pub const MAX_MESSAGE_BYTES: usize = 1 << 30;

/// Topic names, types and encodings longer than this are not a real bag's.
const MAX_NAME_BYTES: usize = 4096;

/// How messages are compressed, from `metadata.yaml`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageCompression {
    None,
    Zstd,
}

/// One `.db3` file of a bag, opened for reading.
pub struct BagFile {
    path: PathBuf,
    conn: Mutex<rusqlite::Connection>,
    compression: MessageCompression,
    /// Topics in id order: the table's id and what Funnel calls the channel.
    topics: Vec<(i64, ChannelMeta)>,
}

impl std::fmt::Debug for BagFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "BagFile({})", self.path.display())
    }
}

/// Whether `bytes` start like an SQLite database.
pub fn is_sqlite(bytes: &[u8]) -> bool {
    bytes.len() >= MAGIC.len() && &bytes[..MAGIC.len()] == MAGIC
}

impl BagFile {
    pub fn open(path: &Path, compression: MessageCompression) -> Result<Self> {
        use rusqlite::OpenFlags;
        // `immutable=1`: no locks, no journal, nothing written beside a finished bag.
        let uri = format!("file:{}?immutable=1", uri_path(path));
        let conn = rusqlite::Connection::open_with_flags(
            uri,
            OpenFlags::SQLITE_OPEN_READ_ONLY
                | OpenFlags::SQLITE_OPEN_URI
                | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| anyhow!("{}: cannot open as an SQLite database: {e}", path.display()))?;
        let topics = read_topics(&conn)
            .with_context(|| format!("{}: reading the bag's topics table", path.display()))?;
        Ok(BagFile {
            path: path.to_path_buf(),
            conn: Mutex::new(conn),
            compression,
            topics,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn conn(&self) -> std::sync::MutexGuard<'_, rusqlite::Connection> {
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Register every topic in the catalogue with its message count and time span.
    pub fn catalogue(&self, file_index: usize, cat: &mut Catalogue) -> Result<()> {
        for (_, meta) in &self.topics {
            register(cat, file_index, meta);
        }
        let conn = self.conn();
        let mut stmt = conn
            .prepare("SELECT topic_id, count(*), min(timestamp), max(timestamp) FROM messages GROUP BY topic_id")
            .map_err(|e| self.error("the messages table", e))?;
        let mut rows = stmt
            .query([])
            .map_err(|e| self.error("the messages table", e))?;
        while let Some(row) = rows
            .next()
            .map_err(|e| self.error("the messages table", e))?
        {
            let (topic_id, count, first, last): (i64, i64, i64, i64) = (
                row.get(0).map_err(|e| self.error("messages.topic_id", e))?,
                row.get(1).map_err(|e| self.error("messages", e))?,
                row.get(2)
                    .map_err(|e| self.error("messages.timestamp", e))?,
                row.get(3)
                    .map_err(|e| self.error("messages.timestamp", e))?,
            );
            let meta = self.topic(topic_id)?;
            cat.count_messages(
                &meta.topic,
                count.max(0) as u64,
                stamp(first)?,
                stamp(last)?,
            );
        }
        cat.schemas += self.topics.len();
        Ok(())
    }

    /// [`Self::catalogue`], then every message of the topics `want` takes, in the order
    /// they were recorded (the table's ids), handed to `on_message` as an MCAP scan would.
    /// `report` is told the fraction of those messages done.
    pub fn scan(
        &self,
        file_index: usize,
        cat: &mut Catalogue,
        want: &mut impl FnMut(&ChannelMeta) -> bool,
        on_message: &mut impl FnMut(&ChannelMeta, &MessageHeader, &[u8], MessageAt) -> Result<()>,
        report: &dyn Fn(f64),
    ) -> Result<()> {
        self.catalogue(file_index, cat)?;
        let wanted: Vec<i64> = self
            .topics
            .iter()
            .filter(|(_, m)| want(m))
            .map(|(id, _)| *id)
            .collect();
        if wanted.is_empty() {
            return Ok(());
        }
        let total: u64 = self
            .topics
            .iter()
            .filter(|(id, _)| wanted.contains(id))
            .map(|(_, m)| cat.channels[&m.topic].count)
            .sum();
        let ids = wanted
            .iter()
            .map(|i| i.to_string())
            .collect::<Vec<_>>()
            .join(",");
        let conn = self.conn();
        let mut stmt = conn
            .prepare(&format!(
                "SELECT id, topic_id, timestamp, data FROM messages WHERE topic_id IN ({ids}) ORDER BY id"
            ))
            .map_err(|e| self.error("the messages table", e))?;
        let mut rows = stmt
            .query([])
            .map_err(|e| self.error("the messages table", e))?;
        let mut done = 0u64;
        let mut inflated = Vec::new();
        while let Some(row) = rows
            .next()
            .map_err(|e| self.error("the messages table", e))?
        {
            let id: i64 = row.get(0).map_err(|e| self.error("messages.id", e))?;
            let topic_id: i64 = row.get(1).map_err(|e| self.error("messages.topic_id", e))?;
            let log_time = stamp(
                row.get(2)
                    .map_err(|e| self.error("messages.timestamp", e))?,
            )?;
            let meta = self.topic(topic_id)?;
            let data = match row.get_ref(3).map_err(|e| self.error("messages.data", e))? {
                rusqlite::types::ValueRef::Blob(b) => b,
                other => bail!(
                    "{}: message {id} on {}: data is {:?}, expected a blob of CDR bytes",
                    self.path.display(),
                    meta.topic,
                    other.data_type()
                ),
            };
            let data = self.payload(data, &mut inflated).with_context(|| {
                format!("{}: message {id} on {}", self.path.display(), meta.topic)
            })?;
            let header = MessageHeader {
                channel_id: meta.id,
                sequence: 0,
                log_time,
                publish_time: log_time,
            };
            let at = MessageAt {
                file: file_index,
                location: Location {
                    chunk: None,
                    offset: id as u64,
                },
            };
            on_message(meta, &header, data, at)
                .with_context(|| format!("message at log time {log_time} ns on {}", meta.topic))?;
            done += 1;
            if done.is_multiple_of(4096) {
                report(done as f64 / total.max(1) as f64);
            }
        }
        Ok(())
    }

    /// The payload of the message with table id `at.location.offset` (see [`Self::scan`]).
    pub fn message(&self, at: MessageAt) -> Result<Vec<u8>> {
        let conn = self.conn();
        let id = at.location.offset as i64;
        let mut stmt = conn
            .prepare_cached("SELECT data FROM messages WHERE id = ?1")
            .map_err(|e| self.error("the messages table", e))?;
        let mut rows = stmt
            .query([id])
            .map_err(|e| self.error("the messages table", e))?;
        let row = rows
            .next()
            .map_err(|e| self.error("the messages table", e))?
            .ok_or_else(|| anyhow!("{}: no message {id}", self.path.display()))?;
        let rusqlite::types::ValueRef::Blob(data) =
            row.get_ref(0).map_err(|e| self.error("messages.data", e))?
        else {
            bail!("{}: message {id}: data is not a blob", self.path.display());
        };
        let mut inflated = Vec::new();
        Ok(self.payload(data, &mut inflated)?.to_vec())
    }

    /// The message bytes as stored, or inflated into `buf` for a bag compressed per message.
    fn payload<'a>(&self, data: &'a [u8], buf: &'a mut Vec<u8>) -> Result<&'a [u8]> {
        if data.len() > MAX_MESSAGE_BYTES {
            bail!(
                "{} bytes, more than the {MAX_MESSAGE_BYTES} a message may hold",
                data.len()
            );
        }
        match self.compression {
            MessageCompression::None => Ok(data),
            MessageCompression::Zstd => {
                inflate_bounded(data, buf)?;
                Ok(buf)
            }
        }
    }

    fn topic(&self, topic_id: i64) -> Result<&ChannelMeta> {
        self.topics
            .binary_search_by_key(&topic_id, |t| t.0)
            .map(|i| &self.topics[i].1)
            .map_err(|_| {
                anyhow!(
                    "{}: a message names topic id {topic_id}, which the topics table does not have",
                    self.path.display()
                )
            })
    }

    fn error(&self, what: &str, e: rusqlite::Error) -> anyhow::Error {
        anyhow!("{}: reading {what}: {e}", self.path.display())
    }
}

/// Inflate one zstd frame into `out`, refusing more than [`MAX_MESSAGE_BYTES`].
fn inflate_bounded(data: &[u8], out: &mut Vec<u8>) -> Result<()> {
    use std::io::Read;
    out.clear();
    let decoder = zstd::stream::read::Decoder::new(data)
        .map_err(|e| anyhow!("not a zstd-compressed message: {e}"))?;
    decoder
        .take(MAX_MESSAGE_BYTES as u64 + 1)
        .read_to_end(out)
        .map_err(|e| anyhow!("the zstd-compressed message does not inflate: {e}"))?;
    if out.len() > MAX_MESSAGE_BYTES {
        bail!("the compressed message inflates past {MAX_MESSAGE_BYTES} bytes");
    }
    Ok(())
}

fn stamp(ns: i64) -> Result<u64> {
    u64::try_from(ns).map_err(|_| anyhow!("a message has a negative timestamp ({ns} ns)"))
}

/// Percent-encode what an SQLite URI path cannot hold as it is.
fn uri_path(path: &Path) -> String {
    let mut out = String::new();
    for c in path.to_string_lossy().chars() {
        match c {
            '?' | '#' | '%' => out.push_str(&format!("%{:02X}", c as u32)),
            c => out.push(c),
        }
    }
    out
}

fn read_topics(conn: &rusqlite::Connection) -> Result<Vec<(i64, ChannelMeta)>> {
    let mut stmt = conn
        .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
        .map_err(|e| {
            anyhow!("{e} (a rosbag2 sqlite3 bag has a topics table with id, name, type and serialization_format)")
        })?;
    let mut rows = stmt.query([])?;
    let mut topics = Vec::new();
    while let Some(row) = rows.next()? {
        let id: i64 = row.get(0)?;
        let text = |i: usize, what: &str| -> Result<String> {
            let s: String = row.get(i).map_err(|e| anyhow!("topic {id}: {what}: {e}"))?;
            if s.len() > MAX_NAME_BYTES {
                bail!(
                    "topic {id}: its {what} is {} bytes long (at most {MAX_NAME_BYTES})",
                    s.len()
                );
            }
            Ok(s)
        };
        let (name, ty, format) = (
            text(1, "name")?,
            text(2, "type")?,
            text(3, "serialization_format")?,
        );
        if topics.len() >= u16::MAX as usize {
            bail!("more than {} topics", u16::MAX);
        }
        let channel = topics.len() as u16 + 1;
        topics.push((
            id,
            ChannelMeta {
                id: channel,
                topic: name,
                message_encoding: format,
                schema_id: channel,
                schema_name: ty,
                schema_encoding: "ros2msg".into(),
                schema_data: Vec::new(),
            },
        ));
    }
    topics.sort_by_key(|t| t.0);
    if topics.windows(2).any(|w| w[0].0 == w[1].0) {
        bail!("two topics share an id");
    }
    Ok(topics)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inflation_is_bounded_and_checked() {
        let packed = zstd::bulk::compress(&[7u8; 1000], 3).unwrap();
        let mut out = Vec::new();
        inflate_bounded(&packed, &mut out).unwrap();
        assert_eq!(out, vec![7u8; 1000]);
        assert!(inflate_bounded(b"not zstd at all", &mut out).is_err());
    }

    #[test]
    fn uri_paths_escape_query_characters() {
        assert_eq!(
            uri_path(Path::new("/a/b?c#d%e.db3")),
            "/a/b%3Fc%23d%25e.db3"
        );
    }
}
