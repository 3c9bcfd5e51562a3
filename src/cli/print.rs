#![allow(unused_imports)]
use super::*;
use crate::log::{self, LoadOptions, TopicOverrides};
use crate::robot::{ChainSpec, RobotModel};
use crate::sim;
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// How the found controllers cover the task's named stages (the tower task's rubric).
pub(crate) fn print_stage_report(rep: &crate::eval::stages::StageReport) {
    let per_move: Vec<usize> = rep.moves.iter().map(|m| m.controllers.len()).collect();
    println!(
        "\nstages: {} named stages, {} controllers found over {} block moves ({} per move), {} unique symbols{}",
        rep.stage_names.len(),
        rep.found.len(),
        rep.moves.len(),
        per_move.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" "),
        rep.unique_symbols,
        if rep.splits > 0 { format!(", {} controllers inside a stage (splits)", rep.splits) } else { String::new() }
    );
    println!("how the stages combine (each | is one controller):");
    for (pattern, count) in &rep.patterns {
        println!("  {count} move(s): {pattern}");
    }
}

/// A run as text: what was derived, found and scored.
pub(crate) fn print_record(r: &crate::pipeline::record::RunRecord) {
    let (s, m, d) = (&r.spec, &r.summary, &r.derived);
    println!(
        "{}: {} samples of {} joints, prior {}, N = {}, seed {} (run {})",
        s.log, m.samples, m.dof, s.prior, s.particles, s.seed, r.id
    );
    for w in &r.warnings {
        println!("  warning: {w}");
    }
    for n in &r.notes {
        println!("  note: {n}");
    }
    println!(
        "derived from the log: sample interval {:.4} s; horizon M = {} samples; gain scale {:.3}/s (initial gains {:.3}..{:.3}); control noise R sd {} [{}]",
        d.sample_interval,
        d.horizon,
        d.gain_scale,
        d.gain_range.0,
        d.gain_range.1,
        d.control_noise.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(" "),
        if d.control_noise_derived { "velocity noise x control_noise_scale" } else { "from config" }
    );
    let n = &m.n_eff;
    println!(
        "N_eff: mean {:.2}  max {:.2}  min {:.2}  IQR {:.2}",
        n.mean, n.max, n.min, n.iqr
    );
    // The curve's first points, where K is chosen.
    let mut curve = r
        .elbow
        .iter()
        .take(12)
        .map(|e| e.value.map_or("-".into(), |v| format!("{v:.3}")))
        .collect::<Vec<_>>()
        .join(" ");
    if r.elbow.len() > 12 {
        curve.push_str(" ...");
    }
    println!(
        "switch dips: {}; controllers found: {}; K = {} ({} method; {} for K = 1..{}: {})",
        m.switch_dips,
        m.controllers,
        m.k,
        s.method,
        r.elbow.first().map_or("curve", |e| e.measure.as_str()),
        r.elbow.len(),
        if curve.is_empty() { "-".into() } else { curve }
    );
    println!(
        "trace ({}): {}",
        m.trace_len,
        r.symbols()
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    );
    println!("\nprogram:\n{}", r.program_text);
    if let Some(sc) = &r.score {
        println!(
            "score vs ground truth: boundary P {:.3} R {:.3} F1 {:.3} (tolerance {} samples, {}/{} matched); controllers {} (true {}); trace edit distance {} (lengths {} vs {}); program matches: {}",
            sc.precision, sc.recall, sc.f1, sc.tolerance, sc.matched, sc.true_boundaries, sc.found_controllers, sc.true_controllers,
            sc.edit_distance, sc.trace_len, sc.true_trace_len, if sc.program_matches { "yes" } else { "no" }
        );
    }
    let t = &r.timings;
    println!(
        "time: load {:.3} s, prior {:.3} s, filter {:.3} s, symbols {:.3} s, induce {:.4} s, score {:.4} s",
        t.load_s, t.stages.prior_s, t.stages.filter_s, t.stages.symbols_s, t.stages.induce_s, t.stages.score_s
    );
}

pub(crate) fn report_problems(listing: &crate::session::Listing) {
    for p in &listing.problems {
        eprintln!("warning: skipped {}: {}", p.path, p.error);
    }
    if listing.unfinished > 0 {
        eprintln!(
            "note: {} save(s) in progress or left unfinished by interrupted runs are not listed (`funnel sessions clean` removes old ones)",
            listing.unfinished
        );
    }
}
