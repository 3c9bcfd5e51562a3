//! A log that is still being recorded: an MCAP file (or a rosbag2 folder of them) that a
//! writer appends to chunk by chunk and closes with its summary and footer.
//!
//! [`GrowingLog::poll`] reads what the writer has added since the last poll and keeps
//! the whole records ([`complete_prefix`]): a chunk that is half written is waited for.
//! The bytes are copied into memory rather than mapped, because a writer that restarts
//! the file truncates it, and a mapped page past the new end would kill the reader.

use super::mcap_records::{complete_prefix, MAGIC};
use super::mcap_scan::LogData;
use anyhow::{Context, Result};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// The most a followed log may hold in memory (its bytes are copied, see the module).
pub const MAX_FOLLOW_BYTES: u64 = 16 << 30;

/// Bytes compared at the start of a file, and before where the last poll stopped, to
/// notice a writer that started the file again.
const IDENTITY_BYTES: usize = 4096;

/// What a poll found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Change {
    /// Nothing new in whole records.
    Quiet,
    /// New whole records.
    Grew,
    /// The writer started again (the file shrank, or bytes already read changed): what
    /// was read is dropped, and reading starts over.
    Restarted(String),
}

struct FileState {
    path: PathBuf,
    bytes: Vec<u8>,
    /// Whole records in `bytes`.
    complete: usize,
    finished: bool,
    /// When the writer last changed the file, as the file system says.
    modified: Option<std::time::SystemTime>,
}

/// A log being recorded, read as it grows.
pub struct GrowingLog {
    path: PathBuf,
    files: Vec<FileState>,
}

impl GrowingLog {
    /// Follow `path`, which need not exist yet (the recorder may not have started).
    pub fn new(path: &Path) -> Self {
        GrowingLog {
            path: path.to_path_buf(),
            files: Vec::new(),
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The MCAP files now in the log (one, or a rosbag2 folder's in order); none while
    /// the recorder has not created it.
    fn current_files(&self) -> Result<Vec<PathBuf>> {
        if !self.path.exists() {
            return Ok(Vec::new());
        }
        if !self.path.is_dir() {
            return Ok(vec![self.path.clone()]);
        }
        // rosbag2 writes metadata.yaml when it closes the bag; until then its files are
        // the folder's .mcap files in name order (it numbers them _0, _1, ...).
        match super::mcap_scan::log_files(&self.path) {
            Ok(files) => Ok(files),
            Err(_) => Ok(Vec::new()),
        }
    }

    /// Read what the writer has added.
    pub fn poll(&mut self) -> Result<Change> {
        let paths = self.current_files()?;
        let mut change = Change::Quiet;
        if paths.len() < self.files.len()
            || paths.iter().zip(&self.files).any(|(p, f)| *p != f.path)
        {
            self.files.clear();
            change = Change::Restarted(format!(
                "the files of {} changed: reading it again from the start",
                self.path.display()
            ));
        }
        for path in paths.iter().skip(self.files.len()) {
            self.files.push(FileState {
                path: path.clone(),
                bytes: Vec::new(),
                complete: 0,
                finished: false,
                modified: None,
            });
        }
        let mut total: u64 = 0;
        for i in 0..self.files.len() {
            let f = &mut self.files[i];
            if let Some(why) = read_more(f)? {
                self.files.truncate(i);
                for p in paths.iter().skip(i) {
                    self.files.push(FileState {
                        path: p.clone(),
                        bytes: Vec::new(),
                        complete: 0,
                        finished: false,
                        modified: None,
                    });
                }
                read_more(&mut self.files[i])?;
                change = Change::Restarted(why);
            }
            let f = &mut self.files[i];
            let before = f.complete;
            let prefix = complete_prefix(&f.bytes);
            f.complete = prefix.len;
            f.finished = prefix.finished;
            if f.complete > before && change == Change::Quiet {
                change = Change::Grew;
            }
            total += f.bytes.len() as u64;
        }
        if total > MAX_FOLLOW_BYTES {
            anyhow::bail!(
                "{}: the log being followed has grown past {} GB, which Funnel keeps in memory while following; \
                 run on the finished file instead",
                self.path.display(),
                MAX_FOLLOW_BYTES >> 30
            );
        }
        Ok(change)
    }

    /// Whether every file has its footer: the writer has closed the log. In a rosbag2
    /// folder, also its metadata.yaml: a recorder that splits the bag closes one file
    /// before it opens the next, and writes the metadata only when it stops.
    pub fn finished(&self) -> bool {
        !self.files.is_empty()
            && self.files.iter().all(|f| f.finished)
            && (!self.path.is_dir() || self.path.join("metadata.yaml").is_file())
    }

    /// When the writer last wrote to the log (its newest file's modification time).
    pub fn modified(&self) -> Option<std::time::SystemTime> {
        self.files.iter().filter_map(|f| f.modified).max()
    }

    /// Bytes of whole records so far.
    pub fn complete_bytes(&self) -> u64 {
        self.files.iter().map(|f| f.complete as u64).sum()
    }

    /// Bytes read that are not yet whole records (a chunk being written).
    pub fn pending_bytes(&self) -> u64 {
        self.files
            .iter()
            .map(|f| (f.bytes.len() - f.complete) as u64)
            .sum()
    }

    /// The whole records so far, as a log to load; `None` before any.
    pub fn data(&self) -> Result<Option<LogData>> {
        let files: Vec<(PathBuf, Vec<u8>)> = self
            .files
            .iter()
            .filter(|f| f.complete > MAGIC.len())
            .map(|f| (f.path.clone(), f.bytes[..f.complete].to_vec()))
            .collect();
        if files.is_empty() {
            return Ok(None);
        }
        LogData::growing(files).map(Some)
    }
}

/// Append what the file has gained; `Some(why)` when it was started again instead.
fn read_more(f: &mut FileState) -> Result<Option<String>> {
    let mut file = match std::fs::File::open(&f.path) {
        Ok(file) => file,
        // Removed between listing and reading: the next poll sees the new state.
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok((!f.bytes.is_empty()).then(|| format!("{} was removed", f.path.display())))
        }
        Err(e) => return Err(e).with_context(|| format!("cannot open {}", f.path.display())),
    };
    let meta = file
        .metadata()
        .with_context(|| format!("cannot read {}", f.path.display()))?;
    f.modified = meta.modified().ok();
    let len = meta.len();
    // Bytes after the whole records are read again each time: a writer fills in a
    // chunk's header after its data.
    f.bytes.truncate(f.complete);
    let have = f.bytes.len() as u64;
    if len < have {
        f.bytes.clear();
        f.complete = 0;
        f.finished = false;
        return Ok(Some(format!(
            "{} shrank from {have} to {len} bytes: the writer started it again",
            f.path.display()
        )));
    }
    // Whole records already read must still be there: the start, and just before the end.
    if have > 0 {
        let head = IDENTITY_BYTES.min(have as usize);
        let tail_from = (have as usize).saturating_sub(IDENTITY_BYTES).max(head);
        let mut now = vec![0u8; head];
        file.read_exact(&mut now)
            .with_context(|| format!("cannot read {}", f.path.display()))?;
        let mut same = now == f.bytes[..head];
        if same && tail_from < have as usize {
            let mut now = vec![0u8; have as usize - tail_from];
            file.seek(SeekFrom::Start(tail_from as u64))?;
            file.read_exact(&mut now)
                .with_context(|| format!("cannot read {}", f.path.display()))?;
            same = now == f.bytes[tail_from..];
        }
        if !same {
            f.bytes.clear();
            f.complete = 0;
            f.finished = false;
            return Ok(Some(format!(
                "{} was written again from the start",
                f.path.display()
            )));
        }
    }
    if len > have {
        file.seek(SeekFrom::Start(have))?;
        (&mut file)
            .take(len - have)
            .read_to_end(&mut f.bytes)
            .with_context(|| format!("cannot read {}", f.path.display()))?;
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture() -> Vec<u8> {
        std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/fixtures/inspection.mcap"
        ))
        .unwrap()
    }

    #[test]
    fn a_file_read_in_pieces_ends_at_whole_records_and_finishes_at_its_footer() {
        let whole = fixture();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("growing.mcap");
        let mut log = GrowingLog::new(&path);
        assert_eq!(log.poll().unwrap(), Change::Quiet);
        assert!(log.data().unwrap().is_none());
        let mut last = 0;
        let mut grew = 0;
        for cut in (0..whole.len())
            .step_by(whole.len() / 37)
            .chain([whole.len()])
        {
            std::fs::write(&path, &whole[..cut]).unwrap();
            if log.poll().unwrap() == Change::Grew {
                grew += 1;
            }
            let now = log.complete_bytes();
            assert!(now >= last && now <= cut as u64, "{now} of {cut}");
            last = now;
            assert_eq!(log.finished(), cut == whole.len());
        }
        assert!(grew > 1, "grew {grew} times");
        assert_eq!(log.complete_bytes(), whole.len() as u64);
        assert_eq!(log.pending_bytes(), 0);
    }

    #[test]
    fn a_writer_that_starts_again_is_noticed() {
        let whole = fixture();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("growing.mcap");
        let mut log = GrowingLog::new(&path);
        std::fs::write(&path, &whole[..whole.len() / 2]).unwrap();
        assert_eq!(log.poll().unwrap(), Change::Grew);
        // Shorter: started again.
        std::fs::write(&path, &whole[..whole.len() / 4]).unwrap();
        assert!(matches!(log.poll().unwrap(), Change::Restarted(_)));
        // Same length or longer, but different bytes where the last read ended.
        let mut other = whole.clone();
        let at = log.files[0].complete - 10;
        other[at] ^= 0xff;
        std::fs::write(&path, &other).unwrap();
        assert!(matches!(log.poll().unwrap(), Change::Restarted(_)));
        assert_eq!(log.files[0].bytes.len(), whole.len());
    }

    #[test]
    fn a_rosbag2_folder_is_followed_until_its_metadata_is_written() {
        let whole = fixture();
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("bag");
        let mut log = GrowingLog::new(&bag);
        assert_eq!(log.poll().unwrap(), Change::Quiet);
        std::fs::create_dir(&bag).unwrap();
        assert_eq!(log.poll().unwrap(), Change::Quiet);
        let file = bag.join("bag_0.mcap");
        std::fs::write(&file, &whole[..whole.len() / 2]).unwrap();
        assert_eq!(log.poll().unwrap(), Change::Grew);
        let half = log.data().unwrap().expect("whole records");
        let demo = crate::log::load_growing(&bag, half, &Default::default()).unwrap();
        assert!(
            demo.len() > 100,
            "{} samples from half the file",
            demo.len()
        );
        std::fs::write(&file, &whole).unwrap();
        assert_eq!(log.poll().unwrap(), Change::Grew);
        // The file is closed, but the recorder may open another: not finished yet.
        assert!(!log.finished());
        std::fs::write(
            bag.join("metadata.yaml"),
            "rosbag2_bagfile_information:\n  relative_file_paths:\n    - bag_0.mcap\n",
        )
        .unwrap();
        assert_eq!(log.poll().unwrap(), Change::Quiet);
        assert!(log.finished());
        let demo =
            crate::log::load_growing(&bag, log.data().unwrap().unwrap(), &Default::default())
                .unwrap();
        let batch = crate::log::load_demo(&bag, &Default::default()).unwrap();
        assert_eq!(demo.positions, batch.positions);
    }
}
