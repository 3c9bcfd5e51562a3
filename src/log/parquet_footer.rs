//! A Parquet file's footer checked before polars reads it. polars trusts the counts in a
//! footer (it reserves room for as many row groups as the file says there are), so a
//! damaged or hostile file of a few kilobytes could ask for gigabytes. The footer is
//! Thrift's compact encoding; this walks it without knowing the schema, and refuses any
//! list, string or map longer than the bytes left to hold it, nesting past a depth, and
//! row or value counts past what Funnel reads.
//!
//! polars reads page headers with no bound of its own either (a statistics string in
//! one may claim gigabytes), so every page header of every column chunk is walked the
//! same way, within the chunk's declared bytes, and its page sizes bounded.

use anyhow::{anyhow, Context, Result};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Parquet's magic, at both ends of a file; the footer's length stands just before the end.
const MAGIC: &[u8; 4] = b"PAR1";
/// Deepest nesting of structs and lists a footer may have (real ones reach about 6).
const MAX_DEPTH: usize = 32;
/// Most rows a file, a row group or a column chunk may declare.
pub const MAX_ROWS: i64 = 1 << 26;
/// Most bytes a column chunk may declare it holds once decompressed.
pub const MAX_CHUNK_BYTES: i64 = 4 << 30;
/// Most bytes a page may hold once decompressed (LeRobot's pages are about 1 MB).
pub const MAX_PAGE_BYTES: i64 = 256 << 20;
/// Most values a page may declare (polars reserves room for them before decoding; pyarrow
/// writes at most 20,000 rows a page by default).
pub const MAX_PAGE_VALUES: i64 = 1 << 24;
/// Most bytes of a page header read at once; a longer one is refused.
const MAX_PAGE_HEADER_BYTES: usize = 64 << 10;

/// What the walk found worth bounding.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct FooterFacts {
    pub rows: i64,
    pub row_groups: usize,
    pub pages: usize,
}

/// Where a column chunk's pages are: from its first page (the dictionary's, where it has
/// one) for its stored bytes.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct Chunk {
    data_page: i64,
    dictionary_page: Option<i64>,
    stored: i64,
}

/// Check `path`'s frame (magic at both ends, a footer that fits) and its footer.
pub fn check_file(path: &Path) -> Result<FooterFacts> {
    let bad = |what: String| anyhow!("{}: not a Parquet file ({what})", path.display());
    let mut file =
        std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let len = file
        .metadata()
        .with_context(|| format!("cannot read {}", path.display()))?
        .len();
    if len < 12 {
        return Err(bad(format!("{len} bytes; a Parquet file has at least 12")));
    }
    let mut head = [0u8; 4];
    let mut tail = [0u8; 8];
    file.read_exact(&mut head)
        .and_then(|_| file.seek(SeekFrom::End(-8)))
        .and_then(|_| file.read_exact(&mut tail))
        .with_context(|| format!("cannot read {}", path.display()))?;
    if &head != MAGIC || &tail[4..] != MAGIC {
        return Err(bad(
            "it does not begin and end with PAR1: damaged or truncated".into(),
        ));
    }
    let footer_len = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]) as u64;
    if footer_len > len - 12 {
        return Err(bad(format!(
            "its footer claims {footer_len} bytes of the file's {len}: damaged"
        )));
    }
    let mut footer = vec![0u8; footer_len as usize];
    file.seek(SeekFrom::End(-8 - footer_len as i64))
        .and_then(|_| file.read_exact(&mut footer))
        .with_context(|| format!("cannot read {}'s footer", path.display()))?;
    let (mut facts, chunks) =
        walk_footer(&footer).map_err(|why| bad(format!("damaged footer: {why}")))?;
    let data_end = len - 8 - footer_len;
    for chunk in chunks {
        facts.pages += check_pages(&mut file, chunk, data_end)
            .map_err(|why| bad(format!("damaged column chunk: {why}")))?;
    }
    Ok(facts)
}

/// Walk the page headers of one column chunk; returns how many pages it has.
fn check_pages(
    file: &mut std::fs::File,
    chunk: Chunk,
    data_end: u64,
) -> std::result::Result<usize, String> {
    // Where polars starts reading the chunk: at the dictionary's offset whenever one is given.
    let start = chunk.dictionary_page.unwrap_or(chunk.data_page);
    let end = start.checked_add(chunk.stored);
    let (start, end) = match end {
        Some(end) if start >= 4 && chunk.stored >= 0 && end as u64 <= data_end => {
            (start as u64, end as u64)
        }
        _ => {
            return Err(format!(
            "it claims bytes {start} to {start}+{} of a file whose data ends at byte {data_end}",
            chunk.stored
        ))
        }
    };
    let mut at = start;
    let mut pages = 0;
    let mut buf = Vec::new();
    while at < end {
        let take = ((end - at) as usize).min(MAX_PAGE_HEADER_BYTES);
        buf.resize(take, 0);
        file.seek(SeekFrom::Start(at))
            .and_then(|_| file.read_exact(&mut buf))
            .map_err(|e| format!("cannot read the page header at byte {at}: {e}"))?;
        let mut walk = Walk {
            bytes: &buf,
            at: 0,
            facts: FooterFacts::default(),
            chunks: Vec::new(),
            page: (0, 0),
        };
        walk.structure(0, Place::PageHeader)
            .map_err(|why| format!("page header at byte {at}: {why}"))?;
        let (uncompressed, compressed) = walk.page;
        if !(0..=MAX_PAGE_BYTES).contains(&uncompressed)
            || !(0..=MAX_PAGE_BYTES).contains(&compressed)
        {
            return Err(format!(
                "the page at byte {at} claims {compressed} bytes stored, {uncompressed} decompressed; expected 0 to {MAX_PAGE_BYTES}"
            ));
        }
        at += walk.at as u64 + compressed as u64;
        if at > end {
            return Err(format!(
                "the page before byte {at} runs past its chunk's end at byte {end}"
            ));
        }
        pages += 1;
    }
    Ok(pages)
}

/// Walk a footer (the Thrift-encoded FileMetaData), bounding every length in it.
pub fn check_footer(bytes: &[u8]) -> std::result::Result<FooterFacts, String> {
    walk_footer(bytes).map(|(facts, _)| facts)
}

fn walk_footer(bytes: &[u8]) -> std::result::Result<(FooterFacts, Vec<Chunk>), String> {
    let mut walk = Walk {
        bytes,
        at: 0,
        facts: FooterFacts::default(),
        chunks: Vec::new(),
        page: (0, 0),
    };
    walk.structure(0, Place::FileMetaData)?;
    Ok((walk.facts, walk.chunks))
}

/// The Thrift structs of a footer and a page header, as parquet.thrift declares them.
/// polars reads a field by its id as the type it expects, whatever type the file says,
/// so a field whose declared type differs is refused here: then the walk and polars read
/// the same bytes the same way. Structs polars does not size anything by (unions of
/// logical types, encryption) are walked by their declared types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    FileMetaData,
    SchemaElement,
    KeyValue,
    RowGroup,
    SortingColumn,
    ColumnChunk,
    ColumnMetaData,
    Statistics,
    PageEncodingStats,
    PageHeader,
    DataPageHeader,
    DictionaryPageHeader,
    DataPageHeaderV2,
    Other,
}

/// Thrift compact types.
const BOOL: u8 = 1;
const I16: u8 = 4;
const I32: u8 = 5;
const I64: u8 = 6;
const BINARY: u8 = 8;
const LIST: u8 = 9;
const STRUCT: u8 = 12;

/// What a field must be: its type, a list's element type, and the struct it (or each
/// element) is.
#[derive(Debug, Clone, Copy)]
struct Expect {
    kind: u8,
    element: Option<u8>,
    place: Place,
}

const fn plain(kind: u8) -> Option<Expect> {
    Some(Expect {
        kind,
        element: None,
        place: Place::Other,
    })
}

const fn list(element: u8, place: Place) -> Option<Expect> {
    Some(Expect {
        kind: LIST,
        element: Some(element),
        place,
    })
}

const fn structure(place: Place) -> Option<Expect> {
    Some(Expect {
        kind: STRUCT,
        element: None,
        place,
    })
}

impl Place {
    /// What field `id` of this struct must be; `None` for a field polars skips.
    fn expect(self, id: i16) -> Option<Expect> {
        use Place::*;
        match (self, id) {
            (Other, _) => None,
            (FileMetaData, 1) => plain(I32),
            (FileMetaData, 2) => list(STRUCT, SchemaElement),
            (FileMetaData, 3) => plain(I64),
            (FileMetaData, 4) => list(STRUCT, RowGroup),
            (FileMetaData, 5) => list(STRUCT, KeyValue),
            (FileMetaData, 6) => plain(BINARY),
            (FileMetaData, 7) => list(STRUCT, Other),
            (FileMetaData, 8) => structure(Other),
            (FileMetaData, 9) => plain(BINARY),
            (SchemaElement, 1..=3 | 5..=9) => plain(I32),
            (SchemaElement, 4) => plain(BINARY),
            (SchemaElement, 10) => structure(Other),
            (KeyValue, 1 | 2) => plain(BINARY),
            (RowGroup, 1) => list(STRUCT, ColumnChunk),
            (RowGroup, 2 | 3 | 5 | 6) => plain(I64),
            (RowGroup, 4) => list(STRUCT, SortingColumn),
            (RowGroup, 7) => plain(I16),
            (SortingColumn, 1) => plain(I32),
            (SortingColumn, 2 | 3) => plain(BOOL),
            (ColumnChunk, 1 | 9) => plain(BINARY),
            (ColumnChunk, 2 | 4 | 6) => plain(I64),
            (ColumnChunk, 3) => structure(ColumnMetaData),
            (ColumnChunk, 5 | 7) => plain(I32),
            (ColumnChunk, 8) => structure(Other),
            (ColumnMetaData, 1 | 4 | 15) => plain(I32),
            (ColumnMetaData, 2) => list(I32, Other),
            (ColumnMetaData, 3) => list(BINARY, Other),
            (ColumnMetaData, 5..=7 | 9..=11 | 14) => plain(I64),
            (ColumnMetaData, 8) => list(STRUCT, KeyValue),
            (ColumnMetaData, 12) => structure(Statistics),
            (ColumnMetaData, 13) => list(STRUCT, PageEncodingStats),
            (ColumnMetaData, 16 | 17) => structure(Other),
            (Statistics, 1 | 2 | 5 | 6) => plain(BINARY),
            (Statistics, 3 | 4) => plain(I64),
            (Statistics, 7 | 8) => plain(BOOL),
            (PageEncodingStats, 1..=3) => plain(I32),
            (PageHeader, 1..=4) => plain(I32),
            (PageHeader, 5) => structure(DataPageHeader),
            (PageHeader, 6) => structure(Other),
            (PageHeader, 7) => structure(DictionaryPageHeader),
            (PageHeader, 8) => structure(DataPageHeaderV2),
            (DataPageHeader, 1..=4) => plain(I32),
            (DataPageHeader, 5) => structure(Statistics),
            (DictionaryPageHeader, 1 | 2) => plain(I32),
            (DictionaryPageHeader, 3) => plain(BOOL),
            (DataPageHeaderV2, 1..=6) => plain(I32),
            (DataPageHeaderV2, 7) => plain(BOOL),
            (DataPageHeaderV2, 8) => structure(Statistics),
            _ => None,
        }
    }
}

/// Whether a declared type reads as the wanted one: the integers are all zigzag
/// varints, and a boolean is true or false in its type.
fn reads_as(declared: u8, wanted: u8) -> bool {
    match wanted {
        I16 | I32 | I64 => matches!(declared, I16 | I32 | I64),
        BOOL => matches!(declared, 1 | 2),
        _ => declared == wanted,
    }
}

struct Walk<'a> {
    bytes: &'a [u8],
    at: usize,
    facts: FooterFacts,
    /// Each column chunk met, once its metadata is walked.
    chunks: Vec<Chunk>,
    /// A page header's (uncompressed, compressed) sizes.
    page: (i64, i64),
}

impl Walk<'_> {
    fn left(&self) -> usize {
        self.bytes.len() - self.at
    }

    fn byte(&mut self) -> std::result::Result<u8, String> {
        let b = *self
            .bytes
            .get(self.at)
            .ok_or_else(|| format!("it ends at byte {} inside a field", self.at))?;
        self.at += 1;
        Ok(b)
    }

    fn skip(&mut self, n: usize) -> std::result::Result<(), String> {
        if n > self.left() {
            return Err(format!(
                "a field at byte {} claims {n} bytes; {} are left",
                self.at,
                self.left()
            ));
        }
        self.at += n;
        Ok(())
    }

    fn varint(&mut self) -> std::result::Result<u64, String> {
        let mut value = 0u64;
        for shift in (0..70).step_by(7) {
            let b = self.byte()?;
            value |= u64::from(b & 0x7f).checked_shl(shift).unwrap_or(0);
            if b & 0x80 == 0 {
                return Ok(value);
            }
        }
        Err(format!("a number at byte {} runs past ten bytes", self.at))
    }

    fn zigzag(&mut self) -> std::result::Result<i64, String> {
        let v = self.varint()?;
        Ok((v >> 1) as i64 ^ -((v & 1) as i64))
    }

    /// A count of `each`-byte-at-least items, which must fit in what is left.
    fn count(
        &mut self,
        declared: u64,
        each: usize,
        what: &str,
    ) -> std::result::Result<usize, String> {
        let most = self.left() / each.max(1);
        if declared > most as u64 {
            return Err(format!(
                "a {what} at byte {} claims {declared} items; {} bytes are left",
                self.at,
                self.left()
            ));
        }
        Ok(declared as usize)
    }

    fn structure(&mut self, depth: usize, place: Place) -> std::result::Result<(), String> {
        if depth > MAX_DEPTH {
            return Err(format!(
                "it nests deeper than {MAX_DEPTH} at byte {}",
                self.at
            ));
        }
        let mut id: i16 = 0;
        let mut chunk = Chunk::default();
        loop {
            let header = self.byte()?;
            let kind = header & 0x0f;
            if kind == 0 {
                if place == Place::ColumnMetaData {
                    self.chunks.push(chunk);
                }
                return Ok(());
            }
            let delta = header >> 4;
            id = if delta == 0 {
                i16::try_from(self.zigzag()?)
                    .map_err(|_| format!("a field id at byte {} is out of range", self.at))?
            } else {
                id.wrapping_add(i16::from(delta))
            };
            let field = match place.expect(id) {
                Some(want) => {
                    if !reads_as(kind, want.kind) {
                        return Err(format!(
                            "field {id} of a {place:?} at byte {} has Thrift type {kind}; expected {}",
                            self.at, want.kind
                        ));
                    }
                    if let Some(element) = want.element {
                        let declared = self.bytes.get(self.at).map_or(0, |h| h & 0x0f);
                        if !reads_as(declared, element) {
                            return Err(format!(
                                "the list in field {id} of a {place:?} at byte {} holds Thrift type {declared}; expected {element}",
                                self.at
                            ));
                        }
                    }
                    want.place
                }
                None => Place::Other,
            };
            if matches!(kind, I16 | I32 | I64) {
                let value = self.zigzag()?;
                self.bound(place, id, value)?;
                match (place, id) {
                    (Place::ColumnMetaData, 7) => chunk.stored = value,
                    (Place::ColumnMetaData, 9) => chunk.data_page = value,
                    (Place::ColumnMetaData, 11) => chunk.dictionary_page = Some(value),
                    (Place::PageHeader, 2) => self.page.0 = value,
                    (Place::PageHeader, 3) => self.page.1 = value,
                    _ => {}
                }
            } else {
                self.value(kind, depth + 1, field)?;
            }
        }
    }

    /// Counts in the fields that polars sizes its buffers by.
    fn bound(&mut self, place: Place, id: i16, value: i64) -> std::result::Result<(), String> {
        let (what, most) = match (place, id) {
            (Place::FileMetaData, 3) => ("the file's row count", MAX_ROWS),
            (Place::RowGroup, 3) => ("a row group's row count", MAX_ROWS),
            (Place::ColumnMetaData, 5) => ("a column chunk's value count", MAX_ROWS * 16),
            (Place::ColumnMetaData, 6) => ("a column chunk's size", MAX_CHUNK_BYTES),
            (Place::ColumnMetaData, 7) => ("a column chunk's stored size", MAX_CHUNK_BYTES),
            // num_values, and in a v2 header num_nulls and num_rows.
            (Place::DataPageHeader | Place::DictionaryPageHeader, 1) => {
                ("a page's value count", MAX_PAGE_VALUES)
            }
            (Place::DataPageHeaderV2, 1..=3) => ("a page's value count", MAX_PAGE_VALUES),
            // A v2 header's level lengths.
            (Place::DataPageHeaderV2, 5 | 6) => ("a page's level length", MAX_PAGE_BYTES),
            _ => return Ok(()),
        };
        if !(0..=most).contains(&value) {
            return Err(format!("{what} is {value}; expected 0 to {most}"));
        }
        if (place, id) == (Place::FileMetaData, 3) {
            self.facts.rows = value;
        }
        Ok(())
    }

    fn value(&mut self, kind: u8, depth: usize, place: Place) -> std::result::Result<(), String> {
        if depth > MAX_DEPTH {
            return Err(format!(
                "it nests deeper than {MAX_DEPTH} at byte {}",
                self.at
            ));
        }
        match kind {
            1 | 2 => Ok(()),
            3 => self.skip(1),
            4..=6 => self.varint().map(|_| ()),
            7 => self.skip(8),
            8 => {
                let n = self.varint()?;
                let n = self.count(n, 1, "string")?;
                self.skip(n)
            }
            9 | 10 => {
                let header = self.byte()?;
                let element = header & 0x0f;
                let short = u64::from(header >> 4);
                let declared = if short == 15 { self.varint()? } else { short };
                let n = self.count(declared, 1, "list")?;
                if place == Place::RowGroup {
                    self.facts.row_groups = n;
                }
                for _ in 0..n {
                    match element {
                        // A boolean in a list takes a byte of its own.
                        1 | 2 => self.skip(1)?,
                        _ => self.value(element, depth + 1, place)?,
                    }
                }
                Ok(())
            }
            11 => {
                let declared = self.varint()?;
                let n = self.count(declared, 2, "map")?;
                if n == 0 {
                    return Ok(());
                }
                let kinds = self.byte()?;
                for _ in 0..n {
                    for kind in [kinds >> 4, kinds & 0x0f] {
                        match kind {
                            1 | 2 => self.skip(1)?,
                            _ => self.value(kind, depth + 1, Place::Other)?,
                        }
                    }
                }
                Ok(())
            }
            12 => self.structure(depth, place),
            13 => self.skip(16),
            other => Err(format!(
                "a field at byte {} has Thrift type {other}; expected 1 to 13",
                self.at
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FileMetaData { 1: version = 1, 3: num_rows = rows, 4: row_groups = [RowGroup {3: num_rows}] x groups }
    fn footer(rows: i64, groups: u64) -> Vec<u8> {
        let zig = |v: i64| ((v << 1) ^ (v >> 63)) as u64;
        let varint = |mut v: u64, out: &mut Vec<u8>| loop {
            let b = (v & 0x7f) as u8;
            v >>= 7;
            if v == 0 {
                out.push(b);
                break;
            }
            out.push(b | 0x80);
        };
        let mut out = vec![0x15];
        varint(zig(1), &mut out);
        out.push(0x26);
        varint(zig(rows), &mut out);
        out.push(0x19);
        out.push(0xfc);
        varint(groups, &mut out);
        for _ in 0..groups.min(4) {
            out.push(0x36);
            varint(zig(rows), &mut out);
            out.push(0);
        }
        out.push(0);
        out
    }

    #[test]
    fn a_well_formed_footer_is_walked_to_its_end() {
        let facts = check_footer(&footer(120, 3)).unwrap();
        assert_eq!(
            facts,
            FooterFacts {
                rows: 120,
                row_groups: 3,
                pages: 0
            }
        );
    }

    #[test]
    fn a_file_pyarrow_wrote_has_its_pages_walked() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds-dataset/frames-v21.parquet");
        let facts = check_file(&path).unwrap();
        assert!(facts.rows > 0 && facts.row_groups >= 1, "{facts:?}");
        // One page at least for each of its columns.
        assert!(facts.pages >= 5, "{facts:?}");
    }

    #[test]
    fn a_page_claiming_more_than_its_chunk_is_refused() {
        let from =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds-dataset/frames-v21.parquet");
        let mut bytes = std::fs::read(from).unwrap();
        // The first page header follows the magic: field 2 (uncompressed size) and field 3
        // (compressed size) are i32s; make the compressed size far larger than the file.
        assert_eq!(bytes[4], 0x15, "a page header's first field");
        let at = 5 + bytes[5..].iter().position(|b| b & 0x80 == 0).unwrap() + 1;
        assert_eq!(bytes[at], 0x15, "its second field");
        let mut varint = at + 1;
        while bytes[varint] & 0x80 != 0 {
            varint += 1;
        }
        assert_eq!(bytes[varint + 1], 0x15, "its third field");
        let mut end = varint + 2;
        while bytes[end] & 0x80 != 0 {
            bytes[end] = 0xff;
            end += 1;
        }
        bytes[end] = 0x7f;
        let dir = std::env::temp_dir().join(format!("funnel-footer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("damaged.parquet");
        std::fs::write(&path, &bytes).unwrap();
        let why = check_file(&path).unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).ok();
        assert!(
            why.contains("damaged.parquet") && why.contains("column chunk"),
            "{why}"
        );
    }

    #[test]
    fn a_list_longer_than_the_footer_is_refused_before_anything_is_reserved() {
        let why = check_footer(&footer(120, 1 << 40)).unwrap_err();
        assert!(
            why.contains("list") && why.contains("claims 1099511627776 items"),
            "{why}"
        );
    }

    #[test]
    fn row_counts_past_the_bound_and_negative_ones_are_refused() {
        assert!(check_footer(&footer(MAX_ROWS + 1, 1))
            .unwrap_err()
            .contains("row count"));
        assert!(check_footer(&footer(-5, 1)).unwrap_err().contains("is -5"));
    }

    #[test]
    fn a_field_of_another_type_than_parquet_declares_is_refused() {
        // FileMetaData field 5 (key-value metadata, a list) declared as an i32: polars
        // would read it as a list regardless.
        let mut bytes = footer(10, 1);
        bytes.pop();
        bytes.extend([0x15, 0x02, 0x00]);
        let why = check_footer(&bytes).unwrap_err();
        assert!(
            why.contains("field 5 of a FileMetaData") && why.contains("expected 9"),
            "{why}"
        );
    }

    #[test]
    fn truncation_and_deep_nesting_are_refused() {
        let whole = footer(10, 2);
        for cut in 0..whole.len() {
            assert!(check_footer(&whole[..cut]).is_err(), "cut at {cut}");
        }
        // A struct inside a struct, 100 deep, in the one field of FileMetaData that is a
        // struct walked by its declared types (field 8, encryption).
        let deep: Vec<u8> = std::iter::once(0x8c)
            .chain(std::iter::repeat_n(0x1c, 100))
            .chain(std::iter::repeat_n(0, 102))
            .collect();
        assert!(check_footer(&deep).unwrap_err().contains("deeper"));
    }
}
