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

#[derive(Args)]
pub(crate) struct ExecuteArgs {
    /// Run id (or a unique part of it, or `last`) whose program is executed.
    pub(crate) run: String,
    /// Grounding networks from `funnel ground`.
    #[arg(long)]
    pub(crate) grounding: PathBuf,
    /// Which grounding in --grounding runs on one scene: keypoint (the default when the
    /// folder has it) or paper. With --scenes, every grounding in the folder runs.
    #[arg(long, value_parser = ["keypoint", "paper"])]
    pub(crate) method: Option<String>,
    /// The scene: `original` (the demo's), or a seed for a rearranged one.
    #[arg(long, default_value = "original")]
    pub(crate) scene: String,
    /// Instead of one scene: this many rearranged scenes (seeds 1..N), every grounding in
    /// --grounding and the end-to-end network alone, each execution explained and stored
    /// as a session (tags execute, method:M).
    #[arg(long)]
    pub(crate) scenes: Option<usize>,
    /// Write the execution as an MCAP log.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// The end-to-end network for the comparison (default: the bundled one).
    #[arg(long)]
    pub(crate) model: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn execute(a: ExecuteArgs) -> Result<()> {
    use crate::grounding::{self, execute as ex, Method};
    use crate::pipeline::record::{ExecutionOutcome, RunRecord};
    let store = a.store.store();
    let (record, demo) = run_and_demo(&store, &a.run, &a.load)?;
    grounding::check_supported(&demo)?;
    let robot = RobotModel::bundled_pr2_arm();
    let goals = grounding::symbol_goals(&record);
    let groundings = grounding::load_groundings(&a.grounding)?;
    for g in &groundings {
        if g.symbols() != goals.len() {
            anyhow::bail!(
                "{}: the {} grounding has {} symbols, run {} has {}",
                a.grounding.display(),
                g.method().name(),
                g.symbols(),
                record.id,
                goals.len()
            );
        }
    }
    let original = demo_scene(&demo)?;
    let objects = ex::symbol_objects(&original, &goals);
    let trace = crate::program::expand(&record.program);
    let gains: Vec<f64> = {
        let mut c = record.clusters.clone();
        c.sort_by_key(|c| c.cluster);
        c.iter().map(|c| c.gain).collect()
    };
    let write = |rec: &sim::Recording, scene: &sim::Scene, path: &std::path::Path| {
        sim::write_mcap(path, &robot, crate::robot::PR2_ARM_URDF, scene, rec, None)
    };
    // An execution is explained with the demo run's own settings and the baseline prior.
    let cfg = crate::inference::Config::from_toml_str(&record.spec.config_toml)
        .with_context(|| format!("run {}'s stored configuration", record.id))?;
    let inputs = crate::pipeline::RunInputs::new(
        crate::pipeline::PriorSpec::Baseline,
        cfg,
        0,
        record.spec.tolerance,
    )?;
    // Explain an executed log like any demo, and keep it as a session.
    let explain =
        |path: &std::path::Path, outcome: &ex::Outcome, seed: Option<u64>| -> Result<RunRecord> {
            let job = crate::pipeline::Job::load(
                path,
                &LoadOptions {
                    skip_images: true,
                    ..Default::default()
                },
                inputs.clone(),
            )?;
            let mut r = job.explain(|_, _| {})?;
            r.tags = vec!["execute".into(), format!("method:{}", outcome.method)];
            r.execution = Some(ExecutionOutcome {
                method: outcome.method.clone(),
                source_run: record.id.clone(),
                scene_seed: seed,
                intended: outcome.intended.clone(),
                visited: outcome.visited.clone(),
                success: outcome.success,
                reach_errors_m: outcome.reach_errors_m.clone(),
            });
            Ok(r)
        };
    if let Some(n) = a.scenes {
        let model_path = a
            .model
            .clone()
            .unwrap_or_else(crate::attribution::bundled_model_path);
        let model = crate::attribution::Model::load(&model_path)
            .with_context(|| format!("loading the end-to-end network {}", model_path.display()))?;
        let dir = tempfile_dir()?;
        let names: Vec<String> = groundings
            .iter()
            .map(|g| g.method().name().to_string())
            .chain(["end-to-end".to_string()])
            .collect();
        let mut tally: Vec<ex::Tally> = names.iter().map(|m| ex::Tally::new(m)).collect();
        let t0 = std::time::Instant::now();
        let intended: Vec<usize> = trace.iter().map(|&s| objects[s]).collect();
        for i in 1..=n as u64 {
            let scene = ex::rearranged_scene(&robot, i);
            let mut runs = Vec::new();
            for g in &groundings {
                match ex::run_grounded(&robot, &scene, &trace, &gains, g, &objects) {
                    Ok(run) => runs.push(Some(run)),
                    Err(e) => {
                        eprintln!("[{i}/{n}] scene {i}: {e:#}");
                        runs.push(None);
                    }
                }
            }
            runs.push(Some(ex::run_end_to_end(
                &robot,
                &scene,
                &model,
                &intended,
                demo.times.last().copied().unwrap_or(40.0),
            )?));
            let mut line = Vec::new();
            for (k, run) in runs.iter_mut().enumerate() {
                let Some((rec, out)) = run.as_mut() else {
                    tally[k].add_unread(intended.len());
                    line.push(format!("{} not read", names[k]));
                    continue;
                };
                let path = dir.join(format!("scene{i}-{}.mcap", out.method));
                rec.frames.clear();
                write(rec, &scene, &path)?;
                let mut r = explain(&path, out, Some(i))?;
                r.spec.log = format!("execute:{}:scene{i}:{}", record.id, out.method);
                store.save(&r)?;
                let _ = std::fs::remove_file(&path);
                tally[k].add(out);
                line.push(format!(
                    "{} {} ({}/{} moves)",
                    out.method,
                    if out.success { "ok" } else { "FAILED" },
                    out.moves_right(),
                    out.intended.len()
                ));
            }
            eprintln!("[{i}/{n}] scene {i}: {}", line.join(", "));
        }
        let per = t0.elapsed().as_secs_f64() / n as f64;
        if a.json {
            println!(
                "{}",
                serde_json::to_string_pretty(
                    &serde_json::json!({"scenes": n, "methods": tally, "seconds_per_scene": per})
                )?
            );
        } else {
            println!("over {n} rearranged scenes ({per:.1} s per scene for all methods):");
            println!(
                "{:<11} {:>13} {:>16} {:>22} {:>22}",
                "method",
                "scenes ok",
                "moves right",
                "goal error cm med/max",
                "reach error cm med/max"
            );
            let cm = |(m, w): (f64, f64)| {
                if m.is_finite() {
                    format!("{:.2} / {:.2}", 100.0 * m, 100.0 * w)
                } else {
                    "-".into()
                }
            };
            for t in &tally {
                println!(
                    "{:<11} {:>13} {:>16} {:>22} {:>22}",
                    t.method,
                    format!(
                        "{}/{} ({:.0}%)",
                        t.scenes_ok,
                        t.scenes,
                        100.0 * t.scenes_ok as f64 / t.scenes.max(1) as f64
                    ),
                    format!(
                        "{}/{} ({:.0}%)",
                        t.moves_right,
                        t.moves,
                        100.0 * t.moves_right as f64 / t.moves.max(1) as f64
                    ),
                    cm(ex::Tally::median_worst(&t.goal_errors_m)),
                    cm(ex::Tally::median_worst(&t.reach_errors_m))
                );
            }
            println!("goal error: from a move's grounded goal to its object's true goal (tool frame); reach error: from where the move ended (within the switching radius of its goal, as the demonstrator's moves end) to that goal; a move is right when the arm ends within {} cm of its object's goal and nearer it than any other", 100.0 * ex::VISIT_RADIUS_M);
            println!("stored as sessions: funnel compare --tag execute --by method");
        }
        return Ok(());
    }
    let method = a
        .method
        .as_deref()
        .map(|m| Method::parse(m).expect("clap checked --method"));
    let grounding = &groundings[grounding::pick_grounding(&groundings, method, &a.grounding)?];
    let want = grounding.method();
    let (scene, seed) = match a.scene.as_str() {
        "original" => (original.clone(), None),
        s => {
            let seed: u64 = s
                .parse()
                .map_err(|_| anyhow::anyhow!("--scene: '{s}' is neither `original` nor a seed"))?;
            (ex::rearranged_scene(&robot, seed), Some(seed))
        }
    };
    let t0 = std::time::Instant::now();
    let (mut rec, outcome) = ex::run_grounded(&robot, &scene, &trace, &gains, grounding, &objects)?;
    let exec_s = t0.elapsed().as_secs_f64();
    // Rendering and compressing the camera frames is most of the writing; the explanation
    // does not read them, so only a log the user keeps has them.
    if a.out.is_none() {
        rec.frames.clear();
    }
    let tmp;
    let path = match &a.out {
        Some(p) => p.clone(),
        None => {
            tmp = tempfile_dir()?;
            tmp.join("execution.mcap")
        }
    };
    write(&rec, &scene, &path)?;
    let explained = explain(&path, &outcome, seed)?;
    let saved = store.save(&explained)?;
    let total_s = t0.elapsed().as_secs_f64();
    let same = ex::same_program(&trace, &crate::program::expand(&explained.program));
    let mut report = serde_json::json!({"outcome": outcome, "execute_s": exec_s, "execute_and_explain_s": total_s, "log": path, "session": explained.id, "same_program": same, "k_demo": goals.len(), "k_executed": explained.summary.k});
    if seed.is_none() {
        let step = 10;
        let a_traj: Vec<Vec<f64>> = rec.positions.iter().step_by(step).cloned().collect();
        let b_traj: Vec<Vec<f64>> = (0..demo.len())
            .step_by(step)
            .map(|t| demo.position(t).to_vec())
            .collect();
        let (dtw, rmse) = ex::dtw(&a_traj, &b_traj);
        report["fidelity"] = serde_json::json!({"dtw_mean_rad": dtw, "joint_rmse_rad": rmse, "demo_program": record.program_text, "executed_program": explained.program_text});
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    let show = |v: &[usize]| {
        v.iter()
            .map(|&o| {
                if o == usize::MAX {
                    "-".to_string()
                } else {
                    o.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join(",")
    };
    println!(
        "executed run {}'s program ({} instructions, {} grounding) on {}: {}/{} moves reached the intended object (goal error median {:.2} cm, worst {:.2} cm; reach error median {:.2} cm, worst {:.2} cm): {}; {} samples in {exec_s:.2} s, {total_s:.2} s with the explanation\n  visited  {}\n  intended {}",
        record.id,
        trace.len(),
        want.name(),
        seed.map_or("the demo's scene".to_string(), |s| format!("rearranged scene {s}")),
        outcome.moves_right(),
        trace.len(),
        100.0 * ex::Tally::median_worst(&outcome.goal_errors_m).0,
        100.0 * ex::Tally::median_worst(&outcome.goal_errors_m).1,
        100.0 * ex::Tally::median_worst(&outcome.reach_errors_m).0,
        100.0 * ex::Tally::median_worst(&outcome.reach_errors_m).1,
        if outcome.success { "success" } else { "FAILED" },
        outcome.samples,
        show(&outcome.visited),
        show(&outcome.intended)
    );
    println!(
        "explaining the execution: K = {} (demo {}), {}",
        explained.summary.k,
        goals.len(),
        if same {
            "the same program (trace equal up to relabelling)".to_string()
        } else {
            format!("a different program: {}", explained.program_text)
        }
    );
    if let Some(f) = report.get("fidelity") {
        println!("fidelity to the demonstration: DTW {:.4} rad mean, joint RMSE {:.4} rad along the DTW path", f["dtw_mean_rad"].as_f64().unwrap_or(f64::NAN), f["joint_rmse_rad"].as_f64().unwrap_or(f64::NAN));
    }
    if a.out.is_some() {
        println!(
            "wrote {}; explained as session {} ({})",
            path.display(),
            explained.id,
            saved.display()
        );
    }
    Ok(())
}

/// A scratch folder for executions that are explained and then dropped.
pub(crate) fn tempfile_dir() -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("funnel-execute-{}", std::process::id()));
    std::fs::create_dir_all(&d).with_context(|| format!("cannot create {}", d.display()))?;
    Ok(d)
}
