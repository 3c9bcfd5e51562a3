//! MCAP records, read with every length checked against the bytes that hold it before
//! anything is allocated. The `mcap` crate's readers size buffers from declared lengths
//! first (a damaged string length of 3 GB, or a chunk's uncompressed size of 8e18,
//! reaches the allocator, whose failure aborts the process), so Funnel reads the few
//! record types it needs itself and keeps the crate for writing.
//!
//! Each message comes with where it lives (a chunk's offset in the file and the
//! message's offset in the chunk's records), so that a message can be fetched again
//! later without another pass: images are decoded on demand this way.

use anyhow::{anyhow, bail, Result};
use std::io::Read;

pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const ATTACHMENT: u8 = 0x09;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
}

/// Where a message is: the offset of its chunk record in the file (`None` for a message
/// outside any chunk) and the offset of the message record within the chunk's
/// decompressed records (or within the file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    pub chunk: Option<u64>,
    pub offset: u64,
}

#[derive(Debug)]
pub enum Rec<'a> {
    Header {
        profile: String,
        library: String,
    },
    Schema {
        id: u16,
        name: String,
        encoding: String,
        data: &'a [u8],
    },
    Channel {
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
    },
    Message {
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &'a [u8],
    },
    Attachment,
    Metadata,
    Statistics {
        message_count: u64,
        channel_message_counts: Vec<(u16, u64)>,
    },
    Footer {
        summary_start: u64,
    },
    Other,
}

struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if n > self.b.len() - self.pos {
            bail!(
                "{} record: a field needs {n} bytes but only {} remain",
                self.what,
                self.b.len() - self.pos
            );
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u16(&mut self) -> Result<u16> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().unwrap()))
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn string(&mut self) -> Result<String> {
        let n = self.u32()? as usize;
        let what = self.what;
        String::from_utf8(self.take(n)?.to_vec())
            .map_err(|_| anyhow!("{what} record: a string is not UTF-8"))
    }
    fn bytes32(&mut self) -> Result<&'a [u8]> {
        let n = self.u32()? as usize;
        self.take(n)
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = &self.b[self.pos..];
        self.pos = self.b.len();
        s
    }
}

pub fn parse(opcode: u8, body: &[u8]) -> Result<Rec<'_>> {
    let name = match opcode {
        op::HEADER => "Header",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::STATISTICS => "Statistics",
        op::FOOTER => "Footer",
        _ => "",
    };
    let mut c = Cursor {
        b: body,
        pos: 0,
        what: name,
    };
    Ok(match opcode {
        op::HEADER => Rec::Header {
            profile: c.string()?,
            library: c.string()?,
        },
        op::SCHEMA => Rec::Schema {
            id: c.u16()?,
            name: c.string()?,
            encoding: c.string()?,
            data: c.bytes32()?,
        },
        op::CHANNEL => {
            let (id, schema_id, topic, message_encoding) =
                (c.u16()?, c.u16()?, c.string()?, c.string()?);
            // The metadata map must be whole, though Funnel does not use it.
            c.bytes32()?;
            Rec::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
            }
        }
        op::MESSAGE => Rec::Message {
            channel_id: c.u16()?,
            sequence: c.u32()?,
            log_time: c.u64()?,
            publish_time: c.u64()?,
            data: c.rest(),
        },
        op::ATTACHMENT => Rec::Attachment,
        op::METADATA => Rec::Metadata,
        op::STATISTICS => {
            let message_count = c.u64()?;
            c.take(2 + 4 * 4 + 8 * 2)?;
            let map = c.bytes32()?;
            if map.len() % 10 != 0 {
                bail!(
                    "Statistics record: channel message counts of {} bytes are not whole entries",
                    map.len()
                );
            }
            let channel_message_counts = map
                .chunks_exact(10)
                .map(|e| {
                    (
                        u16::from_le_bytes([e[0], e[1]]),
                        u64::from_le_bytes(e[2..10].try_into().unwrap()),
                    )
                })
                .collect();
            Rec::Statistics {
                message_count,
                channel_message_counts,
            }
        }
        op::FOOTER => Rec::Footer {
            summary_start: c.u64()?,
        },
        _ => Rec::Other,
    })
}

/// Split `data[at..]` into the next record: (opcode, body, offset after it).
fn frame(data: &[u8], at: usize) -> Result<Option<(u8, &[u8], usize)>> {
    if at == data.len() {
        return Ok(None);
    }
    if data.len() - at < 9 {
        bail!(
            "truncated MCAP data at byte {at}: {} bytes cannot hold a record header",
            data.len() - at
        );
    }
    let opcode = data[at];
    let len = u64::from_le_bytes(data[at + 1..at + 9].try_into().unwrap());
    let room = (data.len() - at - 9) as u64;
    if len > room {
        bail!("damaged or truncated MCAP data at byte {at}: a record declares {len} bytes but {room} remain");
    }
    let end = at + 9 + len as usize;
    Ok(Some((opcode, &data[at + 9..end], end)))
}

/// A chunk record's fields, its records still compressed.
struct ChunkBody<'a> {
    size: u64,
    crc: u32,
    compression: String,
    records: &'a [u8],
}

fn chunk_body(body: &[u8], at: usize) -> Result<ChunkBody<'_>> {
    let mut c = Cursor {
        b: body,
        pos: 0,
        what: "Chunk",
    };
    let (_, _, size, crc) = (c.u64()?, c.u64()?, c.u64()?, c.u32()?);
    let compression = c.string()?;
    let n = c.u64()?;
    let room = (body.len() - c.pos) as u64;
    if n > room {
        bail!("damaged chunk at byte {at}: it declares {n} bytes of records but holds {room}");
    }
    Ok(ChunkBody {
        size,
        crc,
        compression,
        records: c.take(n as usize)?,
    })
}

/// A reader of the chunk's decompressed records.
fn decompressed<'a>(chunk: &ChunkBody<'a>, at: usize) -> Result<Box<dyn Read + 'a>> {
    Ok(match chunk.compression.as_str() {
        "" => Box::new(chunk.records),
        "zstd" => Box::new(
            zstd::stream::read::Decoder::new(chunk.records)
                .map_err(|e| anyhow!("chunk at byte {at}: {e}"))?,
        ),
        "lz4" => Box::new(
            lz4::Decoder::new(chunk.records).map_err(|e| anyhow!("chunk at byte {at}: {e}"))?,
        ),
        other => {
            bail!("chunk at byte {at}: compression '{other}' is not supported (zstd, lz4 or none)")
        }
    })
}

/// The largest uncompressed chunk accepted in a file of `len` bytes: a chunk can
/// expand beyond the file (compression), but not without bound.
fn chunk_limit(len: usize) -> usize {
    len.saturating_mul(64).clamp(64 << 20, MAX_CHUNK_BYTES)
}

/// The records of a chunk, decompressed and checked against its CRC. `limit` bounds the
/// uncompressed size the chunk may declare.
pub fn chunk_records(body: &[u8], limit: usize, at: usize) -> Result<Vec<u8>> {
    let chunk = chunk_body(body, at)?;
    let size = chunk.size;
    if size > limit as u64 {
        bail!("damaged chunk at byte {at}: it declares {size} bytes uncompressed, more than Funnel accepts ({limit})");
    }
    // Grown as data arrives, never sized from the declared length alone.
    let mut out = Vec::with_capacity(
        (size as usize)
            .min(chunk.records.len().saturating_mul(16))
            .min(limit),
    );
    decompressed(&chunk, at)?
        .take(size + 1)
        .read_to_end(&mut out)
        .map_err(|e| {
            anyhow!(
                "damaged chunk at byte {at}: {} data does not decompress: {e}",
                chunk.compression
            )
        })?;
    if out.len() as u64 != size {
        bail!(
            "damaged chunk at byte {at}: it declares {size} bytes uncompressed but holds {}",
            out.len()
        );
    }
    if chunk.crc != 0 {
        let actual = crc32fast::hash(&out);
        if actual != chunk.crc {
            bail!(
                "damaged chunk at byte {at}: CRC {actual:08x} where the chunk says {:08x}",
                chunk.crc
            );
        }
    }
    Ok(out)
}

/// Records of one file in order, chunks unpacked, each message with its location.
pub struct Walker<'a> {
    data: &'a [u8],
    at: usize,
    limit: usize,
    chunk: Option<(u64, Vec<u8>, usize)>,
    done: bool,
    /// The whole records of a file still being written: its end is not a truncation.
    open_ended: bool,
    /// Bytes of the file handed out since the last call to `take_consumed`.
    consumed_from: usize,
}

/// The most a chunk may declare as its uncompressed size, whatever the file.
pub const MAX_CHUNK_BYTES: usize = 4 << 30;

impl<'a> Walker<'a> {
    pub fn new(data: &'a [u8]) -> Result<Self> {
        if data.len() < 8 || &data[..8] != MAGIC {
            bail!("not an MCAP file (it does not start with the MCAP magic bytes)");
        }
        let limit = chunk_limit(data.len());
        Ok(Walker {
            data,
            at: 8,
            limit,
            chunk: None,
            done: false,
            open_ended: false,
            consumed_from: 8,
        })
    }

    /// A walker over the whole records of a file still being written
    /// ([`complete_prefix`]): reaching the end of `data` without a footer ends the walk.
    pub fn open_ended(data: &'a [u8]) -> Result<Self> {
        Ok(Walker {
            open_ended: true,
            ..Walker::new(data)?
        })
    }

    /// The byte range of the file fully read since the last call (so a memory map can
    /// let those pages go).
    pub fn take_consumed(&mut self) -> std::ops::Range<usize> {
        let r = self.consumed_from..self.at;
        self.consumed_from = self.at;
        r
    }

    /// The next record and its location; `f` sees it while its bytes are borrowed.
    pub fn next<T>(
        &mut self,
        mut f: impl FnMut(Rec<'_>, Location) -> Result<T>,
    ) -> Result<Option<T>> {
        loop {
            if let Some((chunk_at, records, pos)) = &mut self.chunk {
                match frame(records, *pos)
                    .map_err(|e| anyhow!("in the chunk at byte {chunk_at}: {e}"))?
                {
                    Some((opcode, body, end)) => {
                        let loc = Location {
                            chunk: Some(*chunk_at),
                            offset: *pos as u64,
                        };
                        *pos = end;
                        let at = *chunk_at;
                        let rec = parse(opcode, body)
                            .map_err(|e| anyhow!("in the chunk at byte {at}: {e}"))?;
                        return f(rec, loc).map(Some);
                    }
                    None => self.chunk = None,
                }
            }
            if self.done {
                return Ok(None);
            }
            let Some((opcode, body, end)) = frame(self.data, self.at)? else {
                if self.open_ended {
                    self.done = true;
                    return Ok(None);
                }
                bail!(
                    "truncated MCAP file: it ends at byte {} without a footer",
                    self.data.len()
                );
            };
            let at = self.at;
            self.at = end;
            match opcode {
                op::CHUNK => {
                    let records = chunk_records(body, self.limit, at)?;
                    self.chunk = Some((at as u64, records, 0));
                }
                op::FOOTER => {
                    self.done = true;
                    if self.data.len() - end < 8 || &self.data[end..end + 8] != MAGIC {
                        bail!("truncated or damaged MCAP file: no closing magic after the footer at byte {at}");
                    }
                    let rec = parse(opcode, body)?;
                    return f(
                        rec,
                        Location {
                            chunk: None,
                            offset: at as u64,
                        },
                    )
                    .map(Some);
                }
                _ => {
                    let rec = parse(opcode, body).map_err(|e| anyhow!("at byte {at}: {e}"))?;
                    return f(
                        rec,
                        Location {
                            chunk: None,
                            offset: at as u64,
                        },
                    )
                    .map(Some);
                }
            }
        }
    }
}

/// How much of a file that may still be being written is whole records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CompletePrefix {
    /// Bytes from the start that are the magic and whole records (and, once the file is
    /// finished, its footer and closing magic).
    pub len: usize,
    /// The footer and closing magic are there: the writer has finished the file.
    pub finished: bool,
}

/// The longest prefix of `data` made of whole records. A writer appends records, and
/// writes a chunk's header last (it reserves it with lengths of all ones, then seeks
/// back), so a record that does not fit in what is there yet is still being written:
/// the prefix stops before it. Nothing is decompressed; chunk CRCs are checked when the
/// prefix is read.
pub fn complete_prefix(data: &[u8]) -> CompletePrefix {
    let mut at = MAGIC.len();
    if data.len() < at || &data[..at] != MAGIC {
        return CompletePrefix {
            len: 0,
            finished: false,
        };
    }
    while let Ok(Some((opcode, body, end))) = frame(data, at) {
        match opcode {
            op::CHUNK if chunk_body(body, at).is_err() => break,
            op::FOOTER => {
                if data.len() - end >= MAGIC.len() && &data[end..end + MAGIC.len()] == MAGIC {
                    return CompletePrefix {
                        len: end + MAGIC.len(),
                        finished: true,
                    };
                }
                break;
            }
            _ => {}
        }
        at = end;
    }
    CompletePrefix {
        len: at,
        finished: false,
    }
}

/// The summary section's records, when the file has one (read from the footer).
pub fn summary<'a>(data: &'a [u8], mut f: impl FnMut(Rec<'a>) -> Result<()>) -> Result<bool> {
    let footer_len = 9 + 20;
    if data.len() < 8 + footer_len + 8 || &data[data.len() - 8..] != MAGIC {
        return Ok(false);
    }
    let at = data.len() - 8 - footer_len;
    if data[at] != op::FOOTER {
        return Ok(false);
    }
    let Rec::Footer { summary_start } = parse(op::FOOTER, &data[at + 9..at + footer_len])? else {
        unreachable!()
    };
    if summary_start == 0 || summary_start as usize >= at {
        return Ok(false);
    }
    let section = &data[..at];
    let mut pos = summary_start as usize;
    while let Some((opcode, body, end)) = frame(section, pos)? {
        f(parse(opcode, body)?)?;
        pos = end;
    }
    Ok(true)
}

/// Fetch the message at `loc` again: its log time and payload.
pub fn message_at(
    data: &[u8],
    loc: Location,
    chunk_records_of: &mut dyn FnMut(u64) -> Result<std::sync::Arc<Vec<u8>>>,
) -> Result<(u64, Vec<u8>)> {
    let get = |buf: &[u8], at: usize| -> Result<(u64, Vec<u8>)> {
        match frame(buf, at)? {
            Some((op::MESSAGE, body, _)) => match parse(op::MESSAGE, body)? {
                Rec::Message { log_time, data, .. } => Ok((log_time, data.to_vec())),
                _ => unreachable!(),
            },
            _ => bail!("no message record at offset {at}"),
        }
    };
    match loc.chunk {
        None => get(data, loc.offset as usize),
        Some(c) => {
            let records = chunk_records_of(c)?;
            get(&records, loc.offset as usize)
        }
    }
}

/// The chunk's records at file offset `at`, decompressed only as far as the record at
/// `offset` reaches (a frame near the start of a chunk does not pay for the rest). The
/// chunk's CRC was checked when the log was scanned.
pub fn chunk_prefix(data: &[u8], at: u64, offset: u64) -> Result<Vec<u8>> {
    let Some((op::CHUNK, body, _)) = frame(data, at as usize)? else {
        bail!("no chunk record at byte {at}")
    };
    let chunk = chunk_body(body, at as usize)?;
    let size = chunk.size;
    if offset + 9 > size {
        bail!("damaged chunk at byte {at}: no record at offset {offset} of its {size} bytes");
    }
    let mut reader = decompressed(&chunk, at as usize)?;
    let mut out = Vec::new();
    let mut fill = |out: &mut Vec<u8>, upto: u64| -> Result<()> {
        let have = out.len() as u64;
        if upto > have {
            (&mut reader).take(upto - have).read_to_end(out)?;
        }
        if (out.len() as u64) < upto {
            bail!("damaged chunk at byte {at}: it ends before byte {upto} of its records");
        }
        Ok(())
    };
    fill(&mut out, offset + 9)?;
    let len = u64::from_le_bytes(
        out[offset as usize + 1..offset as usize + 9]
            .try_into()
            .unwrap(),
    );
    if len > size - offset - 9 {
        bail!("damaged chunk at byte {at}: a record runs past its end");
    }
    fill(&mut out, offset + 9 + len)?;
    Ok(out)
}
