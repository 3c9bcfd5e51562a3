//! Typed errors of reading a log, for callers that act on what went wrong (a missing
//! file, a file that is not MCAP, a topic the log lacks); each names the file or channel.
//! Errors deeper in a log (a damaged record, a message that does not decode) stay
//! messages with their file and offset.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("cannot open {}: {source}", path.display())]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{} is not an MCAP file (it does not start with the MCAP magic bytes) nor a rosbag2 sqlite3 database", path.display())]
    NotMcap { path: PathBuf },
    #[error("{} is a folder with neither metadata.yaml nor .mcap files", path.display())]
    EmptyFolder { path: PathBuf },
    #[error("{} says the bag is compressed ({how}); decompress it first (`ros2 bag decompress`, or `zstd -d` on each file and edit the metadata), or record it with per-message compression", metadata.display())]
    CompressedBag { metadata: PathBuf, how: String },
    #[error("{} lists {}, which does not exist", metadata.display(), file.display())]
    MissingBagFile { metadata: PathBuf, file: PathBuf },
    #[error(
        "a topic override (load option `topics`) is ROLE=TOPIC (roles: {roles}), got '{item}'"
    )]
    BadOverride { item: String, roles: String },
    #[error("topic override (load option `topics`): unknown role '{role}' (roles: {roles})")]
    UnknownRole { role: String, roles: String },
    #[error("topic override (load option `topics`) {role}={topic}: the log has no topic '{topic}' (topics: {available})")]
    NoSuchTopic {
        role: &'static str,
        topic: String,
        available: String,
    },
}
