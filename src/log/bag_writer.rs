//! Writing a log (MCAP or a bag) as a rosbag2 sqlite3 bag: for users whose tools read
//! bags, and for checking that a bag and its MCAP give the same run. Reading bags is
//! `sqlite_bag`'s; this writer sits above both readers, since it reads any log.

use super::catalogue::ChannelMeta;
use anyhow::{anyhow, bail, Context, Result};
use std::path::Path;

/// rosbag2's sqlite3 tables as storage version 8 lays them out (ROS 2 Iron; Humble's
/// version 5 has the same topics and messages columns).
const BAG_SCHEMA: &str = "
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL, type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, encoding TEXT NOT NULL,
  encoded_message_definition TEXT NOT NULL, type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
INSERT INTO schema VALUES (8, 'funnel');
";

/// Write every message of a log (MCAP or a bag) as a rosbag2 sqlite3 bag in the new folder
/// `dir`: `files` databases split by message count, each message zstd-compressed when
/// `compress`, and the `metadata.yaml` rosbag2 writes. For users whose tools read bags,
/// and for checking that a bag and its MCAP give the same run.
pub fn write_bag(
    log: &super::mcap_scan::LogData,
    dir: &Path,
    files: usize,
    compress: bool,
) -> Result<()> {
    if dir.exists() {
        bail!("{} exists: a bag is written to a new folder", dir.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut messages: Vec<(u16, u64, Vec<u8>)> = Vec::new();
    let mut topics: Vec<ChannelMeta> = Vec::new();
    super::mcap_scan::scan(
        log,
        |_| true,
        |meta, h, data, _| {
            let i = match topics.iter().position(|t| t.topic == meta.topic) {
                Some(i) => i,
                None => {
                    topics.push(meta.clone());
                    topics.len() - 1
                }
            };
            messages.push((i as u16, h.log_time, data.to_vec()));
            Ok(())
        },
    )?;
    let per_file = messages.len().div_ceil(files.max(1)).max(1);
    let mut names = Vec::new();
    let mut counts: Vec<u64> = vec![0; topics.len()];
    let (mut first, mut last) = (u64::MAX, 0u64);
    for (k, part) in messages.chunks(per_file).enumerate() {
        let name = format!(
            "{}_{k}.db3",
            dir.file_name().and_then(|n| n.to_str()).unwrap_or("bag")
        );
        let path = dir.join(&name);
        let sql = |e: rusqlite::Error| anyhow!("{}: {e}", path.display());
        let conn = rusqlite::Connection::open(&path).map_err(sql)?;
        conn.execute_batch(BAG_SCHEMA).map_err(sql)?;
        let tx = conn.unchecked_transaction().map_err(sql)?;
        for (i, t) in topics.iter().enumerate() {
            tx.execute(
                "INSERT INTO topics VALUES (?1, ?2, ?3, ?4, '', '')",
                rusqlite::params![i as i64 + 1, t.topic, t.schema_name, t.message_encoding],
            )
            .map_err(sql)?;
        }
        for (topic, t, data) in part {
            let blob = if compress {
                zstd::bulk::compress(data, 3)?
            } else {
                data.clone()
            };
            tx.execute(
                "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
                rusqlite::params![*topic as i64 + 1, *t as i64, blob],
            )
            .map_err(sql)?;
            counts[*topic as usize] += 1;
            first = first.min(*t);
            last = last.max(*t);
        }
        tx.commit().map_err(sql)?;
        names.push(name);
    }
    let first = if messages.is_empty() { 0 } else { first };
    let mut yaml = format!(
        "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: sqlite3\n  duration:\n    nanoseconds: {}\n  starting_time:\n    nanoseconds_since_epoch: {first}\n  message_count: {}\n  compression_format: '{}'\n  compression_mode: '{}'\n  relative_file_paths:\n",
        last.saturating_sub(first),
        messages.len(),
        if compress { "zstd" } else { "" },
        if compress { "MESSAGE" } else { "" },
    );
    for n in &names {
        yaml.push_str(&format!("  - {n}\n"));
    }
    yaml.push_str("  topics_with_message_count:\n");
    for (t, c) in topics.iter().zip(&counts) {
        yaml.push_str(&format!(
            "  - message_count: {c}\n    topic_metadata:\n      name: {}\n      type: {}\n      serialization_format: {}\n      offered_qos_profiles: ''\n",
            t.topic, t.schema_name, t.message_encoding
        ));
    }
    std::fs::write(dir.join("metadata.yaml"), yaml)
        .with_context(|| format!("cannot write {}", dir.join("metadata.yaml").display()))?;
    Ok(())
}
