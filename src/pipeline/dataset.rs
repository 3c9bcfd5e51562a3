//! A whole dataset read at once (`funnel dataset`): the goals of every episode grouped
//! into one symbol table, so that "above the plate" is the same symbol in episode 3 and
//! episode 40; each episode's trace and program written in those symbols; the program
//! most episodes share (the task's program) and each episode's alignment to it, the steps
//! it misses, adds or swaps; and where each episode idles (its start, its end, inside).
//!
//! Every scale is the dataset's own: joints are weighed by their travel over the dataset,
//! and the symbols are found by aligning the episodes' steps ([`super::steps`]): the same
//! step of a task scatters across episodes further than one episode's places lie apart,
//! so the order of the steps, not one distance, says which goals are one place.

use super::record::RunRecord;
use crate::log::Demo;
use crate::program::{self, Program};
use serde::Serialize;

/// Where an episode idles, as frames `from..to` (end exclusive) and seconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdleSpan {
    pub episode: usize,
    pub kind: IdleKind,
    pub from_frame: usize,
    pub to_frame: usize,
    pub seconds: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IdleKind {
    /// Before the first move: frames a policy learns nothing from.
    Start,
    /// After the last move.
    End,
    /// A rest between moves.
    Inside,
}

/// The episode's rests, as the motions reading finds them (every joint still, speeds
/// relative to each joint's own fast speed), as frames; a rest shorter than twice the
/// velocity estimate's window is left out (the estimate alone can make one that short).
pub fn idle_spans(episode: usize, demo: &Demo) -> Vec<IdleSpan> {
    let n = demo.len();
    let prof = crate::symbols::motions::profile(demo);
    let shortest = 2 * (2 * prof.half_window + 1);
    prof.rests
        .iter()
        .filter(|r| r.end >= r.start + shortest)
        .map(|r| {
            let kind = if prof.is_initial(r) {
                IdleKind::Start
            } else if prof.is_final(r, n) {
                IdleKind::End
            } else {
                IdleKind::Inside
            };
            // A rest the log starts or ends in reaches its first or last frame.
            let (from, to) = match kind {
                IdleKind::Start => (0, r.end),
                IdleKind::End => (r.start, n),
                IdleKind::Inside => (r.start, r.end),
            };
            IdleSpan {
                episode,
                kind,
                from_frame: from,
                to_frame: to,
                seconds: demo.times[to - 1] - demo.times[from],
            }
        })
        .collect()
}

/// One symbol of the dataset: a goal several episodes share.
#[derive(Debug, Clone, Serialize)]
pub struct DatasetSymbol {
    pub symbol: usize,
    /// Mean goal of its members, in [`DatasetSummary::joints`] order (NaN where no member
    /// models the joint).
    pub goal: Vec<f64>,
    /// Episodes whose trace uses it.
    pub episodes: usize,
    /// Episode symbols grouped into it.
    pub members: usize,
}

/// One episode read in the dataset's symbols.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeRow {
    pub episode: usize,
    /// The run that explained it (none where it could not be explained).
    pub run_id: Option<String>,
    /// Its trace in the dataset's symbols (consecutive repeats merged).
    pub trace: Vec<usize>,
    /// Its program induced from that trace, on one line.
    pub program: String,
    pub controllers: usize,
    /// Its own symbols, before the dataset's table.
    pub k: usize,
    /// Edit distance from the task's trace (missing, added, swapped or other steps).
    pub distance: usize,
    pub reason: String,
    /// Why it could not be explained.
    pub error: Option<String>,
    /// Its own symbols in the dataset's: (its symbol, the dataset's).
    pub symbols: Vec<(usize, usize)>,
}

/// The program most episodes share.
#[derive(Debug, Clone, Serialize)]
pub struct TaskProgram {
    pub trace: Vec<usize>,
    pub program: String,
    pub nodes: Program,
    /// Episodes whose trace is exactly the task's.
    pub shared_by: usize,
    /// Episodes explained.
    pub of: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct DatasetSummary {
    /// The joints symbols' goals are given over.
    pub joints: Vec<String>,
    pub episodes: Vec<EpisodeRow>,
    pub symbols: Vec<DatasetSymbol>,
    pub task_program: TaskProgram,
    pub idle: Vec<IdleSpan>,
    /// A goal no alignment of steps placed joins the nearest symbol whose centre is
    /// within this (in units of each joint's travel over the dataset): the median distance
    /// between aligned steps' goals.
    pub tolerance: f64,
    /// How the symbols were found.
    pub tolerance_from: String,
}

/// One episode as the summary takes it: its run, or why there is none.
pub struct EpisodeInput<'a> {
    pub episode: usize,
    pub outcome: Result<&'a RunRecord, String>,
}

/// Read the episodes together. `travel` gives each joint's (lowest, highest) position
/// over the dataset, by name; `idle` every episode's idle spans.
pub fn summarise(
    inputs: &[EpisodeInput],
    travel: &[(String, f64, f64)],
    idle: Vec<IdleSpan>,
) -> DatasetSummary {
    let joints: Vec<String> = travel.iter().map(|(n, ..)| n.clone()).collect();
    let scale: Vec<f64> = travel
        .iter()
        .map(|(_, lo, hi)| (hi - lo).max(f64::MIN_POSITIVE))
        .collect();
    // Every episode's own symbols' goals in the dataset's joints, scaled by their travel.
    struct Goal {
        input: usize,
        cluster: usize,
        raw: Vec<f64>,
        scaled: Vec<f64>,
    }
    let mut goals: Vec<Goal> = Vec::new();
    for (i, input) in inputs.iter().enumerate() {
        let Ok(r) = &input.outcome else { continue };
        for c in &r.clusters {
            let mut raw = vec![f64::NAN; joints.len()];
            for (j, name) in r.joints.iter().enumerate() {
                if let (Some(at), Some(v)) = (joints.iter().position(|n| n == name), c.goal.get(j))
                {
                    raw[at] = *v;
                }
            }
            let scaled = raw
                .iter()
                .zip(travel)
                .zip(&scale)
                .map(|((v, (_, lo, _)), s)| (v - lo) / s)
                .collect();
            goals.push(Goal {
                input: i,
                cluster: c.cluster,
                raw,
                scaled,
            });
        }
    }
    // Each episode's steps, as indices into `goals`, in order (repeats merged).
    let index_of: std::collections::HashMap<(usize, usize), usize> = goals
        .iter()
        .enumerate()
        .map(|(k, g)| ((g.input, g.cluster), k))
        .collect();
    let steps: Vec<Vec<usize>> = inputs
        .iter()
        .enumerate()
        .map(|(i, input)| {
            let mut s: Vec<usize> = Vec::new();
            if let Ok(r) = &input.outcome {
                for row in &r.trace {
                    if let Some(&k) = index_of.get(&(i, row.symbol)) {
                        if s.last() != Some(&k) {
                            s.push(k);
                        }
                    }
                }
            }
            s
        })
        .collect();
    let found = super::steps::labels(
        &goals
            .iter()
            .map(|g| g.scaled.as_slice())
            .collect::<Vec<_>>(),
        &steps,
    );
    let (labels, tolerance, tolerance_from) = (found.of_goal, found.join_within, found.how);
    let label_of: std::collections::HashMap<(usize, usize), usize> = goals
        .iter()
        .zip(&labels)
        .map(|(g, &l)| ((g.input, g.cluster), l))
        .collect();
    // Each episode's trace in the dataset's symbols.
    let traces: Vec<Option<Vec<usize>>> = inputs
        .iter()
        .enumerate()
        .map(|(i, input)| {
            input.outcome.as_ref().ok().map(|r| {
                let mut t: Vec<usize> = Vec::new();
                for row in &r.trace {
                    if let Some(&s) = label_of.get(&(i, row.symbol)) {
                        if t.last() != Some(&s) {
                            t.push(s);
                        }
                    }
                }
                t
            })
        })
        .collect();
    // Symbols numbered by first appearance, episode by episode, then the unused ones.
    let count = labels.iter().max().map_or(0, |m| m + 1);
    let mut new_of: Vec<Option<usize>> = vec![None; count];
    let mut next = 0;
    for &l in traces.iter().flatten().flatten().chain(&labels) {
        if new_of[l].is_none() {
            new_of[l] = Some(next);
            next += 1;
        }
    }
    let renumber = |l: usize| new_of[l].expect("every label is ordered");
    let traces: Vec<Option<Vec<usize>>> = traces
        .into_iter()
        .map(|t| t.map(|t| t.into_iter().map(renumber).collect()))
        .collect();
    let mut members: Vec<Vec<&Goal>> = vec![Vec::new(); count];
    for (g, &l) in goals.iter().zip(&labels) {
        members[renumber(l)].push(g);
    }
    let mut episodes_using = vec![0usize; count];
    for t in traces.iter().flatten() {
        let mut used: Vec<usize> = t.clone();
        used.sort_unstable();
        used.dedup();
        for s in used {
            episodes_using[s] += 1;
        }
    }
    let symbols: Vec<DatasetSymbol> = members
        .iter()
        .enumerate()
        .map(|(s, members)| DatasetSymbol {
            symbol: s,
            goal: (0..joints.len())
                .map(|j| mean_finite(members.iter().map(|g| g.raw[j])))
                .collect(),
            episodes: episodes_using[s],
            members: members.len(),
        })
        .collect();
    let task = task_trace(&traces.iter().flatten().cloned().collect::<Vec<_>>());
    let nodes = program::induce(&task);
    let explained = traces.iter().flatten().count();
    let task_program = TaskProgram {
        program: one_line(&nodes),
        shared_by: traces.iter().flatten().filter(|t| **t == task).count(),
        of: explained,
        trace: task.clone(),
        nodes,
    };
    let episodes = inputs
        .iter()
        .zip(&traces)
        .enumerate()
        .map(|(i, (input, trace))| match (&input.outcome, trace) {
            (Ok(r), Some(t)) => {
                let (distance, ops) = align(&task, t);
                EpisodeRow {
                    episode: input.episode,
                    run_id: Some(r.id.clone()),
                    trace: t.clone(),
                    program: one_line(&program::induce(t)),
                    controllers: r.summary.controllers,
                    k: r.summary.k,
                    distance,
                    reason: reason(&ops),
                    error: None,
                    symbols: goals
                        .iter()
                        .zip(&labels)
                        .filter(|(g, _)| g.input == i)
                        .map(|(g, &l)| (g.cluster, renumber(l)))
                        .collect(),
                }
            }
            (outcome, _) => EpisodeRow {
                episode: input.episode,
                run_id: None,
                trace: Vec::new(),
                program: String::new(),
                controllers: 0,
                k: 0,
                distance: task.len(),
                reason: "not explained".into(),
                error: Some(outcome.as_ref().err().cloned().unwrap_or_default()),
                symbols: Vec::new(),
            },
        })
        .collect();
    DatasetSummary {
        joints,
        episodes,
        symbols,
        task_program,
        idle,
        tolerance,
        tolerance_from,
    }
}

/// The mean of the finite values (NaN where none is: a joint no member models).
fn mean_finite(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, count) = values
        .filter(|v| v.is_finite())
        .fold((0.0, 0usize), |(s, c), v| (s + v, c + 1));
    if count == 0 {
        f64::NAN
    } else {
        sum / count as f64
    }
}

/// The task's trace: the one most episodes have exactly; of as many, the one nearest all
/// the others (fewest edits in all), then the earliest.
fn task_trace(traces: &[Vec<usize>]) -> Vec<usize> {
    // Each distinct trace once, with how many episodes have it, in first-seen order: a
    // dataset of one task repeats a few traces many times.
    let mut distinct: Vec<(&Vec<usize>, usize)> = Vec::new();
    for t in traces {
        match distinct.iter_mut().find(|(u, _)| *u == t) {
            Some((_, n)) => *n += 1,
            None => distinct.push((t, 1)),
        }
    }
    let mut best: Option<(usize, usize, &Vec<usize>)> = None;
    for &(t, same) in &distinct {
        let edits: usize = distinct.iter().map(|&(u, n)| n * align(t, u).0).sum();
        let better = match best {
            None => true,
            Some((s, e, _)) => same > s || (same == s && edits < e),
        };
        if better {
            best = Some((same, edits, t));
        }
    }
    best.map(|b| b.2.clone()).unwrap_or_default()
}

/// One difference between an episode's trace and the task's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Edit {
    /// The task's step at this position (in the task's trace) is missing.
    Missing { step: usize, symbol: usize },
    /// The episode adds this symbol after the task's step `after` (0: before the first).
    Added { after: usize, symbol: usize },
    /// Two of the task's steps come in the other order.
    Swapped {
        step: usize,
        first: usize,
        second: usize,
    },
    /// Another symbol stands where the task has this one.
    Other {
        step: usize,
        task: usize,
        episode: usize,
    },
}

/// Edit distance from `task` to `episode` (missing, added, other steps, and adjacent
/// swaps, each one edit) and the edits, in the task's order.
pub fn align(task: &[usize], episode: &[usize]) -> (usize, Vec<Edit>) {
    let (n, m) = (task.len(), episode.len());
    let mut d = vec![vec![0usize; m + 1]; n + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for j in 0..=m {
        d[0][j] = j;
    }
    for i in 1..=n {
        for j in 1..=m {
            let same = usize::from(task[i - 1] != episode[j - 1]);
            let mut v = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + same);
            if i > 1 && j > 1 && task[i - 1] == episode[j - 2] && task[i - 2] == episode[j - 1] {
                v = v.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = v;
        }
    }
    // Back from the end, preferring matches, then swaps, then the rest.
    let mut edits = Vec::new();
    let (mut i, mut j) = (n, m);
    while i > 0 || j > 0 {
        if i > 0 && j > 0 && task[i - 1] == episode[j - 1] && d[i][j] == d[i - 1][j - 1] {
            i -= 1;
            j -= 1;
        } else if i > 1
            && j > 1
            && task[i - 1] == episode[j - 2]
            && task[i - 2] == episode[j - 1]
            && d[i][j] == d[i - 2][j - 2] + 1
        {
            edits.push(Edit::Swapped {
                step: i - 1,
                first: task[i - 2],
                second: task[i - 1],
            });
            i -= 2;
            j -= 2;
        } else if i > 0 && j > 0 && d[i][j] == d[i - 1][j - 1] + 1 {
            edits.push(Edit::Other {
                step: i,
                task: task[i - 1],
                episode: episode[j - 1],
            });
            i -= 1;
            j -= 1;
        } else if j > 0 && d[i][j] == d[i][j - 1] + 1 {
            edits.push(Edit::Added {
                after: i,
                symbol: episode[j - 1],
            });
            j -= 1;
        } else {
            edits.push(Edit::Missing {
                step: i,
                symbol: task[i - 1],
            });
            i -= 1;
        }
    }
    edits.reverse();
    (d[n][m], edits)
}

/// The edits in words (steps counted from 1).
fn reason(edits: &[Edit]) -> String {
    if edits.is_empty() {
        return "the task's program".into();
    }
    let words: Vec<String> = edits
        .iter()
        .map(|e| match e {
            Edit::Missing { step, symbol } => format!("misses step {step} (S{symbol})"),
            Edit::Added { after: 0, symbol } => format!("adds S{symbol} before step 1"),
            Edit::Added { after, symbol } => {
                format!("adds S{symbol} after step {after} (a re-grasp, a correction or another attempt)")
            }
            Edit::Swapped { step, first, second } => {
                format!("swaps steps {step} and {} (S{second} before S{first})", step + 1)
            }
            Edit::Other { step, task, episode } => {
                format!("S{episode} where the task has S{task} (step {step})")
            }
        })
        .collect();
    let shown = words.len().min(4);
    let mut out = words[..shown].join("; ");
    if words.len() > shown {
        out.push_str(&format!("; and {} more", words.len() - shown));
    }
    out
}

/// Most episodes drawn in the report: the furthest from the task's program first.
pub const REPORT_ROWS: usize = 200;

/// The episodes on one time axis as SVG, each a band coloured by the dataset's symbols,
/// the furthest from the task's program first (where episodes differ shows at the top).
/// `runs` are the explained episodes' records.
pub fn report_svg(title: &str, summary: &DatasetSummary, runs: &[(usize, RunRecord)]) -> String {
    use crate::baselines::timeline::{timeline_svg, Row};
    let mut rows: Vec<&EpisodeRow> = summary
        .episodes
        .iter()
        .filter(|e| e.error.is_none())
        .collect();
    rows.sort_by(|a, b| b.distance.cmp(&a.distance).then(a.episode.cmp(&b.episode)));
    rows.truncate(REPORT_ROWS);
    let record = |e: usize| runs.iter().find(|(x, _)| *x == e).map(|(_, r)| r);
    let interval = runs.first().map_or(1.0, |(_, r)| r.derived.sample_interval);
    let longest = runs
        .iter()
        .map(|(_, r)| r.summary.samples)
        .max()
        .unwrap_or(1);
    let times: Vec<f64> = (0..longest).map(|i| i as f64 * interval).collect();
    let bands: Vec<Row> = rows
        .iter()
        .filter_map(|row| {
            let r = record(row.episode)?;
            let map: std::collections::HashMap<usize, usize> =
                row.symbols.iter().copied().collect();
            Some(Row {
                name: format!("episode {} (distance {})", row.episode, row.distance),
                segments: r
                    .trace
                    .iter()
                    .filter_map(|t| map.get(&t.symbol).map(|&s| (t.start, s)))
                    .collect(),
            })
        })
        .collect();
    let t = &summary.task_program;
    timeline_svg(
        &format!(
            "{title}: task program {} (shared by {} of {}); colours are the dataset's symbols",
            t.program, t.shared_by, t.of
        ),
        &times,
        &bands,
    )
}

/// A program on one line: `S0 S1 for 3: (S2 S3) palindrome(S4 S5)`.
pub fn one_line(nodes: &[program::Node]) -> String {
    nodes
        .iter()
        .map(|n| match n {
            program::Node::Execute { symbol } => format!("S{symbol}"),
            program::Node::Loop { count, body } => format!("for {count}: ({})", one_line(body)),
            program::Node::Palindrome { list } => format!(
                "palindrome({})",
                list.iter()
                    .map(|s| format!("S{s}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            ),
        })
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_names_missing_added_and_swapped_steps() {
        let task = [0, 1, 2, 3, 4];
        assert_eq!(align(&task, &task), (0, vec![]));
        let (d, e) = align(&task, &[0, 1, 3, 4]);
        assert_eq!((d, e), (1, vec![Edit::Missing { step: 3, symbol: 2 }]));
        let (d, e) = align(&task, &[0, 1, 2, 1, 2, 3, 4]);
        assert_eq!(d, 2);
        assert!(e.iter().all(|x| matches!(x, Edit::Added { .. })), "{e:?}");
        let (d, e) = align(&task, &[0, 2, 1, 3, 4]);
        assert!(reason(&e).contains("swaps steps 2 and 3"), "{}", reason(&e));
        assert_eq!(
            (d, e),
            (
                1,
                vec![Edit::Swapped {
                    step: 2,
                    first: 1,
                    second: 2
                }]
            )
        );
    }

    #[test]
    fn the_task_is_the_trace_most_episodes_share() {
        let t = |v: &[usize]| v.to_vec();
        let traces = vec![
            t(&[0, 1, 2]),
            t(&[0, 1, 2]),
            t(&[0, 2]),
            t(&[0, 1, 1, 2]),
            t(&[0, 1, 2]),
        ];
        assert_eq!(task_trace(&traces), vec![0, 1, 2]);
        // No two alike: the one nearest the rest.
        let traces = vec![
            t(&[0, 1, 2, 3]),
            t(&[0, 1, 3]),
            t(&[0, 1, 2, 3, 9]),
            t(&[5, 6]),
        ];
        assert_eq!(task_trace(&traces), vec![0, 1, 2, 3]);
    }

    #[test]
    fn a_program_is_written_on_one_line() {
        assert_eq!(
            one_line(&program::induce(&[0, 1, 2, 1, 2, 3])),
            "S0 for 2: (S1 S2) S3"
        );
    }
}
