//! What a scan of a log finds, whichever storage it is in (MCAP, rosbag2 sqlite3): its
//! channels with their schemas and counts, and where each message is, so it can be read
//! again. The storage readers fill it in; nothing here reads a file.

use super::mcap_records::Location;
use std::collections::BTreeMap;
use std::path::PathBuf;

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

impl Catalogue {
    /// Count `n` messages of a registered topic, logged from `first` to `last` (ns).
    pub(super) fn count_messages(&mut self, topic: &str, n: u64, first: u64, last: u64) {
        let stats = self.channels.get_mut(topic).expect("registered");
        stats.count += n;
        stats.first_ns = Some(stats.first_ns.map_or(first, |t| t.min(first)));
        stats.last_ns = Some(stats.last_ns.map_or(last, |t| t.max(last)));
        self.messages += n;
        self.start_ns = Some(self.start_ns.map_or(first, |t| t.min(first)));
        self.end_ns = Some(self.end_ns.map_or(last, |t| t.max(last)));
    }
}

/// Where a message was found: its file (index into the log's files) and place there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageAt {
    pub file: usize,
    pub location: Location,
}

/// Add a channel of file `file_index` to the catalogue (a topic's channels in several
/// files, or several ids, are one entry).
pub fn register(cat: &mut Catalogue, file_index: usize, meta: &ChannelMeta) {
    let stats = cat
        .channels
        .entry(meta.topic.clone())
        .or_insert_with(|| ChannelStats {
            topic: meta.topic.clone(),
            schema: meta.schema_name.clone(),
            schema_encoding: meta.schema_encoding.clone(),
            message_encoding: meta.message_encoding.clone(),
            ..Default::default()
        });
    stats.ids.push((file_index, meta.id));
}
