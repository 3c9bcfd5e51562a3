//! A stored run out to other tools: CSV, Parquet, JSON, Python, or MCAP channels that
//! open beside the original log in an MCAP viewer.

use super::tables;
use crate::pipeline::record::RunRecord;
use anyhow::{anyhow, bail, Context, Result};
use polars::prelude::*;
use serde_json::json;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum What {
    Trace,
    Steps,
    Controllers,
    Clusters,
    Elbow,
    Program,
}

impl std::str::FromStr for What {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "trace" => What::Trace,
            "steps" => What::Steps,
            "controllers" => What::Controllers,
            "clusters" => What::Clusters,
            "elbow" => What::Elbow,
            "program" => What::Program,
            other => {
                return Err(format!(
                "'{other}' is not a table (trace, steps, controllers, clusters, elbow, program)"
            ))
            }
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Csv,
    Parquet,
    Json,
    Python,
    Mcap,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "csv" => Format::Csv,
            "parquet" => Format::Parquet,
            "json" => Format::Json,
            "python" => Format::Python,
            "mcap" => Format::Mcap,
            other => {
                return Err(format!(
                    "'{other}' is not a format (csv, parquet, json, python, mcap)"
                ))
            }
        })
    }
}

/// Topics of the MCAP export.
pub const N_EFF_TOPIC: &str = "/funnel/n_eff";
pub const CONTROLLER_TOPIC: &str = "/funnel/map_controller";
pub const SYMBOL_TOPIC: &str = "/funnel/symbol";
pub const SEGMENT_TOPIC: &str = "/funnel/segments";

fn csv_line(fields: impl IntoIterator<Item = String>) -> String {
    let mut s = fields
        .into_iter()
        .map(|f| super::compare::csv_field(&f))
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    s
}

fn trace_frame(r: &RunRecord) -> Result<DataFrame> {
    let t = &r.trace;
    Ok(DataFrame::new_infer_height(vec![
        Series::new(
            "run_id".into(),
            t.iter().map(|_| r.id.clone()).collect::<Vec<_>>(),
        )
        .into(),
        Series::new(
            "position".into(),
            t.iter().map(|x| x.position as u64).collect::<Vec<_>>(),
        )
        .into(),
        Series::new(
            "symbol".into(),
            t.iter().map(|x| x.symbol as u64).collect::<Vec<_>>(),
        )
        .into(),
        Series::new(
            "start".into(),
            t.iter().map(|x| x.start as u64).collect::<Vec<_>>(),
        )
        .into(),
        Series::new(
            "start_ns".into(),
            t.iter().map(|x| x.start_ns).collect::<Vec<_>>(),
        )
        .into(),
    ])?)
}

/// CSV with one column per joint for goals, named after the joints.
fn csv(r: &RunRecord, what: What) -> Result<String> {
    let goal_cols =
        |prefix: &str| -> Vec<String> { r.joints.iter().map(|j| format!("{prefix}{j}")).collect() };
    let f = |x: f64| x.to_string();
    let mut out = String::new();
    match what {
        What::Trace => {
            out += &csv_line(["position", "symbol", "start", "start_ns"].map(String::from));
            for t in &r.trace {
                out += &csv_line([
                    t.position.to_string(),
                    t.symbol.to_string(),
                    t.start.to_string(),
                    t.start_ns.to_string(),
                ]);
            }
        }
        What::Steps => {
            out += &csv_line(
                ["sample", "stamp_ns", "n_eff", "log_likelihood"]
                    .map(String::from)
                    .into_iter()
                    .chain(goal_cols("goal_"))
                    .chain(["map_gain".into(), "switched".into()]),
            );
            for s in &r.steps {
                out += &csv_line(
                    [
                        s.sample.to_string(),
                        s.stamp_ns.to_string(),
                        f(s.n_eff),
                        f(s.log_likelihood),
                    ]
                    .into_iter()
                    .chain(s.map_goal.iter().map(|g| f(*g)))
                    .chain([f(s.map_gain), s.switched.to_string()]),
                );
            }
        }
        What::Controllers => {
            out += &csv_line(
                ["index", "start", "peak", "peak_stamp_ns"]
                    .map(String::from)
                    .into_iter()
                    .chain(goal_cols("goal_"))
                    .chain(["gain".into(), "cluster".into()]),
            );
            for c in &r.controllers {
                out += &csv_line(
                    [
                        c.index.to_string(),
                        c.start.map_or(String::new(), |v| v.to_string()),
                        c.peak.to_string(),
                        c.peak_stamp_ns.to_string(),
                    ]
                    .into_iter()
                    .chain(c.goal.iter().map(|g| f(*g)))
                    .chain([f(c.gain), c.cluster.to_string()]),
                );
            }
        }
        What::Clusters => {
            out += &csv_line(
                ["cluster".to_string()]
                    .into_iter()
                    .chain(goal_cols("goal_"))
                    .chain(["gain".into(), "size".into()]),
            );
            for c in &r.clusters {
                out += &csv_line(
                    [c.cluster.to_string()]
                        .into_iter()
                        .chain(c.goal.iter().map(|g| f(*g)))
                        .chain([f(c.gain), c.size.to_string()]),
                );
            }
        }
        What::Elbow => {
            out += &csv_line(["k", "measure", "value"].map(String::from));
            for e in &r.elbow {
                out += &csv_line([
                    e.k.to_string(),
                    e.measure.clone(),
                    e.value.map_or(String::new(), f),
                ]);
            }
        }
        What::Program => bail!("a program is a tree, not a table: export it as python or json"),
    }
    Ok(out)
}

fn to_json(r: &RunRecord, what: What) -> Result<String> {
    let v = match what {
        What::Trace => serde_json::to_value(&r.trace)?,
        What::Steps => json!({"joints": r.joints, "steps": r.steps}),
        What::Controllers => json!({"joints": r.joints, "controllers": r.controllers}),
        What::Clusters => json!({"joints": r.joints, "clusters": r.clusters}),
        What::Elbow => serde_json::to_value(&r.elbow)?,
        What::Program => {
            json!({"program": crate::program::to_json(&r.program), "trace": r.symbols()})
        }
    };
    Ok(serde_json::to_string_pretty(&v)? + "\n")
}

fn to_python(r: &RunRecord, what: What) -> Result<String> {
    match what {
        What::Program => Ok(r.program_text.clone()),
        What::Trace => Ok(format!(
            "# Symbol trace of Funnel run {} ({}).\ntrace = {:?}\n# First sample and log stamp (ns) of each symbol.\nstarts = {:?}\nstarts_ns = {:?}\n",
            r.id,
            r.spec.log,
            r.symbols(),
            r.trace.iter().map(|t| t.start).collect::<Vec<_>>(),
            r.trace.iter().map(|t| t.start_ns).collect::<Vec<_>>()
        )),
        _ => bail!("python export is for the trace and the program; export tables as csv, parquet or json"),
    }
}

fn parquet(r: &RunRecord, what: What) -> Result<Vec<u8>> {
    let mut df = match what {
        What::Trace => trace_frame(r)?,
        What::Steps => tables::steps_frame(r)?,
        What::Controllers => tables::controllers_frame(r)?,
        What::Clusters => tables::clusters_frame(r)?,
        What::Elbow => tables::elbow_frame(r)?,
        What::Program => bail!("a program is a tree, not a table: export it as python or json"),
    };
    let mut buf = Vec::new();
    ParquetWriter::new(&mut buf).finish(&mut df)?;
    Ok(buf)
}

const N_EFF_SCHEMA: &str = r#"{"type":"object","properties":{"sample":{"type":"integer"},"n_eff":{"type":"number"},"log_likelihood":{"type":"number"},"switched":{"type":"integer"}}}"#;
const CONTROLLER_SCHEMA: &str = r#"{"type":"object","properties":{"sample":{"type":"integer"},"joints":{"type":"array","items":{"type":"string"}},"goal":{"type":"array","items":{"type":"number"}},"gain":{"type":"number"}}}"#;
const SEGMENT_SCHEMA: &str = r#"{"type":"object","properties":{"controller":{"type":"integer"},"label":{"type":"string"},"symbol":{"type":"integer"},"start_sample":{"type":"integer"},"start_ns":{"type":"integer"},"end_ns":{"type":"integer"},"joints":{"type":"array","items":{"type":"string"}},"goal":{"type":"array","items":{"type":"number"}},"gain":{"type":"number"}}}"#;
const SYMBOL_SCHEMA: &str = r#"{"type":"object","properties":{"sample":{"type":"integer"},"symbol":{"type":"integer"},"position":{"type":"integer"}}}"#;

/// N_eff and the MAP controller at every step, and the symbol in force, on the log's own
/// timestamps: JSON messages (the MCAP viewer plots them beside the log).
/// The log's own schemas, channels and messages into `w`, as they are (the profile is
/// the log's): an export beside the log shows the run on the log's own timeline.
fn copy_log<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    log: &[u8],
    name: &str,
) -> Result<()> {
    use std::collections::HashMap;
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let mut schemas: HashMap<u16, u16> = HashMap::new();
    for m in mcap::MessageStream::new(log).map_err(|e| anyhow!("{name}: {e}"))? {
        let m = m.map_err(|e| anyhow!("{name}: {e}"))?;
        let id = match channels.get(&m.channel.id) {
            Some(id) => *id,
            None => {
                let schema = match &m.channel.schema {
                    Some(sc) => match schemas.get(&sc.id) {
                        Some(id) => *id,
                        None => {
                            let id = w.add_schema(&sc.name, &sc.encoding, &sc.data)?;
                            schemas.insert(sc.id, id);
                            id
                        }
                    },
                    None => 0,
                };
                let id = w.add_channel(
                    schema,
                    &m.channel.topic,
                    &m.channel.message_encoding,
                    &m.channel.metadata,
                )?;
                channels.insert(m.channel.id, id);
                id
            }
        };
        let h = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&h, &m.data)?;
    }
    Ok(())
}

fn mcap(r: &RunRecord) -> Result<Vec<u8>> {
    mcap_with(r, None)
}

/// The profile in an MCAP file's header (magic, opcode 1, length, then the profile as a
/// length-prefixed string); empty where it cannot be read.
fn profile_of(bytes: &[u8]) -> String {
    let at = |from: usize, n: usize| bytes.get(from..from + n);
    let header = at(8, 1) == Some(&[1]);
    let len = at(17, 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    match (header, len) {
        (true, Some(n)) if n <= 256 => at(21, n)
            .and_then(|p| std::str::from_utf8(p).ok())
            .unwrap_or("")
            .to_string(),
        _ => String::new(),
    }
}

/// The run's channels as MCAP beside the messages of its own log (an MCAP file, checked
/// against the run's content hash), for Foxglove and other MCAP viewers.
pub fn mcap_beside_log(r: &RunRecord, log: &Path) -> Result<Vec<u8>> {
    if !log.is_file() {
        bail!(
            "{}: --with-log copies an MCAP file's messages; the run's log is not one (a bag folder or dataset: export without --with-log)",
            log.display()
        );
    }
    let hash = crate::log::content_hash(log, &Default::default())?;
    if hash != r.spec.log_hash {
        bail!(
            "{} has changed since run {} explained it (its content hash differs)",
            log.display(),
            r.id
        );
    }
    let file =
        std::fs::File::open(log).with_context(|| format!("cannot open {}", log.display()))?;
    // Mapped, not read: a long log need not fit in memory twice. Safety: read only, and
    // Funnel never writes a log it reads.
    let bytes = unsafe { memmap2::Mmap::map(&file) }
        .with_context(|| format!("cannot map {}", log.display()))?;
    mcap_with(r, Some((&bytes, &log.display().to_string())))
}

fn mcap_with(r: &RunRecord, log: Option<(&[u8], &str)>) -> Result<Vec<u8>> {
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new()
            .profile(log.map_or(String::new(), |(bytes, _)| profile_of(bytes)))
            .library(format!("funnel {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(&mut buf)?;
        if let Some((bytes, name)) = log {
            copy_log(&mut w, bytes, name)?;
        }
        let mut channel = |topic: &str, name: &str, schema: &str| -> Result<u16> {
            let sid = w.add_schema(name, "jsonschema", schema.as_bytes())?;
            let meta = [("funnel_run".to_string(), r.id.clone())]
                .into_iter()
                .collect();
            Ok(w.add_channel(sid, topic, "json", &meta)?)
        };
        let n_eff = channel(N_EFF_TOPIC, "funnel.NEff", N_EFF_SCHEMA)?;
        let ctrl = channel(CONTROLLER_TOPIC, "funnel.Controller", CONTROLLER_SCHEMA)?;
        let sym = channel(SYMBOL_TOPIC, "funnel.Symbol", SYMBOL_SCHEMA)?;
        let seg = channel(SEGMENT_TOPIC, "funnel.Segment", SEGMENT_SCHEMA)?;
        let mut seq = [0u32; 4];
        let mut put = |w: &mut mcap::Writer<_>,
                       which: usize,
                       ch: u16,
                       stamp: u64,
                       v: serde_json::Value|
         -> Result<()> {
            seq[which] += 1;
            let h = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq[which],
                log_time: stamp,
                publish_time: stamp,
            };
            w.write_to_known_channel(&h, v.to_string().as_bytes())?;
            Ok(())
        };
        // The symbol in force at a sample: the last trace entry starting at or before it.
        let symbol_at = |sample: usize| r.trace.iter().rposition(|t| t.start <= sample);
        let mut last_symbol = None;
        for s in &r.steps {
            put(
                &mut w,
                0,
                n_eff,
                s.stamp_ns,
                json!({"sample": s.sample, "n_eff": s.n_eff, "log_likelihood": s.log_likelihood, "switched": s.switched}),
            )?;
            put(
                &mut w,
                1,
                ctrl,
                s.stamp_ns,
                json!({"sample": s.sample, "joints": r.joints, "goal": s.map_goal, "gain": s.map_gain}),
            )?;
            if let Some(p) = symbol_at(s.sample) {
                put(
                    &mut w,
                    2,
                    sym,
                    s.stamp_ns,
                    json!({"sample": s.sample, "symbol": r.trace[p].symbol, "position": p}),
                )?;
                last_symbol = Some(p);
            }
        }
        // One message per controller at its start: where it starts and ends, its
        // symbol as a label (a state-transitions panel draws it on the timeline), goal
        // and gain.
        let end_ns = r.steps.last().map_or(0, |s| s.stamp_ns);
        let stamp_of = |sample: usize| {
            r.steps
                .iter()
                .find(|s| s.sample >= sample)
                .map_or(end_ns, |s| s.stamp_ns)
        };
        for (i, c) in r.controllers.iter().enumerate() {
            let start = c.start.unwrap_or(c.peak);
            let next = r.controllers.get(i + 1).map(|n| n.start.unwrap_or(n.peak));
            let (start_ns, stop_ns) = (stamp_of(start), next.map_or(end_ns, stamp_of));
            put(
                &mut w,
                3,
                seg,
                start_ns,
                json!({"controller": c.index, "label": format!("S{}", c.cluster), "symbol": c.cluster,
                       "start_sample": start, "start_ns": start_ns, "end_ns": stop_ns,
                       "joints": r.joints, "goal": c.goal, "gain": c.gain}),
            )?;
        }
        // Without filter steps (change-point segmentation), one symbol message per switch.
        if r.steps.is_empty() || last_symbol.is_none() {
            for t in &r.trace {
                put(
                    &mut w,
                    2,
                    sym,
                    t.start_ns,
                    json!({"sample": t.start, "symbol": t.symbol, "position": t.position}),
                )?;
            }
        }
        w.finish()?;
    }
    Ok(buf.into_inner())
}

/// The bytes of an export.
pub fn render(r: &RunRecord, what: What, format: Format) -> Result<Vec<u8>> {
    Ok(match format {
        Format::Csv => csv(r, what)?.into_bytes(),
        Format::Json => to_json(r, what)?.into_bytes(),
        Format::Python => to_python(r, what)?.into_bytes(),
        Format::Parquet => parquet(r, what)?,
        Format::Mcap => mcap(r)?,
    })
}

/// Write an export to `out` whole (a temporary file renamed into place), or to standard
/// output for `-`.
pub fn write(r: &RunRecord, what: What, format: Format, out: &Path) -> Result<()> {
    write_bytes(&render(r, what, format)?, format, out)
}

/// Write an export's bytes as [`write`] does.
pub fn write_bytes(bytes: &[u8], format: Format, out: &Path) -> Result<()> {
    if out == Path::new("-") {
        use std::io::Write;
        if matches!(format, Format::Parquet | Format::Mcap)
            && std::io::IsTerminal::is_terminal(&std::io::stdout())
        {
            bail!("{format:?} is binary and standard output is a terminal: write it to a file");
        }
        std::io::stdout().write_all(bytes)?;
        return Ok(());
    }
    let name = out
        .file_name()
        .with_context(|| format!("the output path {} names no file", out.display()))?;
    let tmp = out.with_file_name(format!(
        ".{}.part{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, out).with_context(|| format!("cannot write {}", out.display()))?;
    Ok(())
}
