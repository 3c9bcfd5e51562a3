use super::args::LoadArgs;
use crate::log::{self};
use anyhow::{Context, Result};
use std::path::PathBuf;

pub(crate) fn info(path: PathBuf, load: LoadArgs, json: bool) -> Result<()> {
    let info = log::describe(&path, &load.options()?)?;
    // A log that holds no loadable demonstration is described in full, then fails.
    let verdict = match &info.demonstration_problem {
        None => Ok(()),
        Some(p) => Err(anyhow::anyhow!(
            "{}: the demonstration cannot be loaded: {p}",
            path.display()
        )),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&info).context("JSON")?);
        return verdict;
    }
    let mut out = String::new();
    use std::fmt::Write as _;
    writeln!(out, "{}", info.files.join(", ")).unwrap();
    writeln!(out, "{}", info.headline).unwrap();
    if let Some(d) = info.duration_s {
        writeln!(
            out,
            "time span {:.3} s (from {} ns)",
            d,
            info.start_ns.unwrap_or(0)
        )
        .unwrap();
    }
    if !info.channels.is_empty() {
        writeln!(
            out,
            "\n{:<28} {:<32} {:<6} {:>8} {:>9}  role",
            "topic", "schema", "enc", "count", "rate Hz"
        )
        .unwrap();
        for c in &info.channels {
            writeln!(
                out,
                "{:<28} {:<32} {:<6} {:>8} {:>9}  {}",
                c.topic,
                if c.schema.is_empty() { "-" } else { &c.schema },
                c.message_encoding,
                c.count,
                c.rate_hz
                    .map(|r| format!("{r:.1}"))
                    .unwrap_or_else(|| "-".into()),
                c.role.map(|r| r.name()).unwrap_or("-")
            )
            .unwrap();
        }
    }
    if info.joint_topics.len() > 1 {
        writeln!(
            out,
            "\njoint states from {} topics: {} (samples stamped by the first)",
            info.joint_topics.len(),
            info.joint_topics.join(", ")
        )
        .unwrap();
    }
    if !info.joints_found.is_empty() {
        writeln!(
            out,
            "\njoints found ({}): {}",
            info.joints_found.len(),
            info.joints_found.join(", ")
        )
        .unwrap();
        writeln!(
            out,
            "modelled ({}): {}",
            info.modelled_joints.len(),
            info.modelled_joints.join(", ")
        )
        .unwrap();
        if !info.end_joints.is_empty() {
            writeln!(
                out,
                "end joints (modelled when they move): {}",
                info.end_joints.join(", ")
            )
            .unwrap();
        }
    }
    for n in &info.notes {
        writeln!(out, "{n}").unwrap();
    }
    match &info.demonstration_problem {
        None => writeln!(out, "\ndemonstration: loadable").unwrap(),
        Some(_) => writeln!(out, "\ndemonstration: not loadable (see below)").unwrap(),
    }
    print!("{out}");
    verdict
}
