//! How the controllers a run found line up with the named stages of a task (the tower
//! task's rubric): which stages each found controller covers, and the pattern of each
//! block move. The paper found four controllers per block move where the task was coded
//! in eight stages; this report says what Funnel finds on a log.

use crate::log::Demo;
use crate::truth::TrueSegmentation;
use std::collections::BTreeMap;

/// One controller the run found, and the true stages it covers.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FoundController {
    pub start: usize,
    pub end: usize,
    pub symbol: usize,
    /// Indices of the true stages whose samples lie mostly in this controller.
    pub stages: Vec<usize>,
}

/// The controllers of one block move, each as the stage names it covers ("+" joined).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MovePattern {
    pub block: usize,
    pub controllers: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageReport {
    pub stage_names: Vec<String>,
    pub found: Vec<FoundController>,
    pub moves: Vec<MovePattern>,
    /// Each distinct move pattern (" | " joined) and how many moves follow it.
    pub patterns: Vec<(String, usize)>,
    /// Found controllers that cover no stage on their own: a stage split in two.
    pub splits: usize,
    pub unique_symbols: usize,
}

#[derive(serde::Deserialize)]
struct StageRecord {
    name: String,
    block: usize,
    /// The stage's name within its block move ("lower", "close gripper").
    rubric: String,
}

/// The report for a run whose log names its stages (`stages` in the simulator's scene
/// record) and has ground truth; `None` otherwise. `starts` are the samples where each
/// found controller begins (the first is 0) and `symbols` their trace symbols.
pub fn stage_report(demo: &Demo, starts: &[usize], symbols: &[usize]) -> Option<StageReport> {
    let stages: Vec<StageRecord> =
        serde_json::from_value(demo.scene.as_ref()?.get("stages")?.clone()).ok()?;
    let truth = TrueSegmentation::of_samples(demo.truth.as_ref()?);
    let n = demo.len();
    let bounds = |cuts: &[usize], i: usize| -> (usize, usize) {
        (
            if i == 0 { 0 } else { cuts[i - 1] },
            cuts.get(i).copied().unwrap_or(n),
        )
    };
    let mut found: Vec<FoundController> = (0..starts.len())
        .map(|i| FoundController {
            start: starts[i],
            end: starts.get(i + 1).copied().unwrap_or(n),
            symbol: symbols.get(i).copied().unwrap_or(0),
            stages: vec![],
        })
        .collect();
    // Each true segment goes to the found controller that holds most of its samples.
    for (seg, &label) in truth.labels.iter().enumerate() {
        let (a, b) = bounds(&truth.switches, seg);
        let best = found
            .iter()
            .enumerate()
            .max_by_key(|(_, f)| f.end.min(b).saturating_sub(f.start.max(a)))
            .map(|(i, _)| i)?;
        found[best].stages.push(label);
    }
    let name = |i: usize| {
        stages
            .get(i)
            .map_or_else(|| format!("stage {i}"), |s| s.name.clone())
    };
    let step_name = |i: usize| {
        stages
            .get(i)
            .map_or_else(|| format!("stage {i}"), |s| s.rubric.clone())
    };
    let mut moves: Vec<MovePattern> = Vec::new();
    for f in found.iter().filter(|f| !f.stages.is_empty()) {
        let block = stages.get(f.stages[0]).map_or(0, |s| s.block);
        let text = f
            .stages
            .iter()
            .map(|&i| step_name(i))
            .collect::<Vec<_>>()
            .join("+");
        match moves.last_mut() {
            Some(m) if m.block == block => m.controllers.push(text),
            _ => moves.push(MovePattern {
                block,
                controllers: vec![text],
            }),
        }
    }
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    for m in &moves {
        let p = m.controllers.join(" | ");
        if !counts.contains_key(&p) {
            order.push(p.clone());
        }
        *counts.entry(p).or_insert(0) += 1;
    }
    let mut unique: Vec<usize> = symbols.to_vec();
    unique.sort_unstable();
    unique.dedup();
    Some(StageReport {
        stage_names: (0..stages.len()).map(name).collect(),
        splits: found.iter().filter(|f| f.stages.is_empty()).count(),
        found,
        patterns: order.into_iter().map(|p| (p.clone(), counts[&p])).collect(),
        moves,
        unique_symbols: unique.len(),
    })
}
impl StageReport {
    /// Mean number of found controllers per block move (the paper: four); `None`
    /// without moves.
    pub fn controllers_per_move(&self) -> Option<f64> {
        (!self.moves.is_empty()).then(|| {
            self.moves
                .iter()
                .map(|m| m.controllers.len())
                .sum::<usize>() as f64
                / self.moves.len() as f64
        })
    }

    /// How the found controllers cover the task's named stages, as text.
    pub fn to_text(&self) -> String {
        let rep = self;
        use std::fmt::Write;
        let mut out = String::new();
        let per_move: Vec<usize> = rep.moves.iter().map(|m| m.controllers.len()).collect();
        let _ = writeln!(
            out,
            "\nstages: {} named stages, {} controllers found over {} block moves ({} per move), {} unique symbols{}",
            rep.stage_names.len(),
            rep.found.len(),
            rep.moves.len(),
            per_move.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" "),
            rep.unique_symbols,
            if rep.splits > 0 { format!(", {} controllers inside a stage (splits)", rep.splits) } else { String::new() }
        );
        let _ = writeln!(out, "how the stages combine (each | is one controller):");
        for (pattern, count) in &rep.patterns {
            let _ = writeln!(out, "  {count} move(s): {pattern}");
        }
        out
    }
}
