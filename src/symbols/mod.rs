//! From filter reports to a symbol trace (paper, Symbol extraction): peaks of N_eff mark
//! where one controller is clear, the MAP controller at each peak forms a sequence, and
//! K-means with an elbow criterion turns it into symbols.

mod cluster;
pub mod full_rate;
pub mod grasps;
pub mod motions;
mod near;
mod peaks;
pub mod segments;
pub mod visits;

pub use cluster::{cluster_controllers, elbow, fewest_repeats, Clustering};
pub use peaks::{find_dips, peaks_between, smooth};

use crate::inference::{Config, Controller, DerivedScales, StepReport, SymbolMethod};
use crate::log::Demo;
use anyhow::Result;

/// The symbolic reading of one run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Symbols {
    /// Sample index of every switch dip of N_eff.
    pub dips: Vec<usize>,
    /// Sample index of every N_eff peak, one between each pair of dips.
    pub peaks: Vec<usize>,
    /// MAP controller at each peak.
    pub controllers: Vec<Controller>,
    pub clustering: Clustering,
    /// Cluster label of each peak.
    pub peak_labels: Vec<usize>,
    /// Labels with consecutive repeats merged: a controller cannot switch to itself.
    pub trace: Vec<usize>,
    /// Peak index (into `peaks`) where each trace symbol starts.
    pub trace_peaks: Vec<usize>,
    /// Estimated switch samples: the dip between consecutive distinct symbols.
    pub boundaries: Vec<usize>,
    /// Which method read the symbols.
    pub method: SymbolMethod,
    /// With `segments`: the segments, their controllers and the model check's figures.
    pub segmentation: Option<segments::Segmentation>,
    /// With `segments`: when the arm comes to rest between moves, how each segment ends
    /// (see [`motions`]); empty when the proportional segmentation stands.
    pub segment_ends: Vec<motions::SegmentEnd>,
    /// Which reading of the motion gave the segments.
    pub reading: Reading,
    /// Where the arm held still or dwelt at a goal (samples `start..end`), by the rests or
    /// visits readings; empty for the proportional ones.
    pub holds: Vec<(usize, usize)>,
    /// What the reading found about the motion, and what it did about it.
    pub remarks: Vec<String>,
    /// Of `remarks`, those a user must see as warnings.
    pub warnings: Vec<String>,
}

/// The reading of the motion behind a segmentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reading {
    /// The paper's: the MAP controller at each N_eff peak, clustered by K-means.
    Paper,
    /// Proportional controllers, N_eff's candidate switches checked against the model.
    Proportional,
    /// Moves between rests (trajectory controllers and planners; the rests segmenter).
    Rests,
    /// Visits to goals (demonstrations made by people).
    Visits,
}

impl Reading {
    pub fn name(self) -> &'static str {
        match self {
            Reading::Paper => "paper",
            Reading::Proportional => "proportional",
            Reading::Rests => "rests",
            Reading::Visits => "visits",
        }
    }
}

/// Where a reading of the symbols tells how far through its work it is, as a share from
/// 0 to 1; a part of the work is told as its share of the whole.
#[derive(Clone, Copy)]
pub struct Tell<'a> {
    to: Option<&'a dyn Fn(f64)>,
    from: f64,
    span: f64,
}

impl<'a> Tell<'a> {
    pub fn nobody() -> Self {
        Tell {
            to: None,
            from: 0.0,
            span: 1.0,
        }
    }
    pub fn to(f: &'a dyn Fn(f64)) -> Self {
        Tell {
            to: Some(f),
            from: 0.0,
            span: 1.0,
        }
    }
    /// This much of the work (of this part) is done.
    pub fn done(&self, share: f64) {
        if let Some(f) = self.to {
            f(self.from + self.span * share.clamp(0.0, 1.0));
        }
    }
    /// The stretch of this work from share `a` to `b`, told as its own 0 to 1.
    pub fn part(&self, a: f64, b: f64) -> Tell<'a> {
        Tell {
            to: self.to,
            from: self.from + self.span * a,
            span: self.span * (b - a),
        }
    }
}

/// Read the symbols of a run by the configured method.
pub fn extract(
    reports: &[StepReport],
    demo: &Demo,
    scales: &DerivedScales,
    cfg: &Config,
    seed: u64,
) -> Result<Symbols> {
    extract_telling(reports, demo, scales, cfg, seed, Tell::nobody())
}

/// [`extract`], telling how far through it is.
pub fn extract_telling(
    reports: &[StepReport],
    demo: &Demo,
    scales: &DerivedScales,
    cfg: &Config,
    seed: u64,
    tell: Tell,
) -> Result<Symbols> {
    let symbols = match cfg.segments.method {
        SymbolMethod::Paper => extract_paper(reports, demo.sample_interval(), cfg, seed),
        SymbolMethod::Segments => extract_segments(reports, demo, scales, cfg, tell),
    };
    tell.done(1.0);
    symbols
}

/// The proportional segmentation's share of a reading's time, measured on long logs (the
/// readings of rests and visits after it take the rest).
const GROUPING_SHARE: f64 = 0.9;

fn extract_segments(
    reports: &[StepReport],
    demo: &Demo,
    scales: &DerivedScales,
    cfg: &Config,
    tell: Tell,
) -> Result<Symbols> {
    let n_eff: Vec<f64> = reports.iter().map(|r| r.n_eff).collect();
    let dt = demo.sample_interval();
    let to_samples = |s: f64| ((s / dt).round() as usize).max(1);
    let smoothed = smooth(&n_eff, to_samples(cfg.peaks.smoothing_seconds));
    let separation = to_samples(cfg.peaks.min_separation_seconds);
    let dips = find_dips(
        &n_eff,
        cfg.segments.candidate_fraction * cfg.particles as f64,
        separation,
    );
    // The velocity noise itself, before the filter's safety factor.
    let noise: Vec<f64> = if scales.control_noise_derived {
        scales
            .control_noise
            .iter()
            .map(|s| s / cfg.control_noise_scale)
            .collect()
    } else {
        scales.control_noise.clone()
    };
    let settings = segments::SegmentSettings {
        penalty_scale: cfg.segments.penalty_scale,
        continuous: demo.continuous_joints(),
        changepoint: cfg.segments.segmenter == crate::inference::Segmenter::Changepoint,
        // Estimated velocities mix the controls on either side of a switch over their window.
        halo: demo.velocity_half_window,
    };
    let prof = motions::profile(demo);
    let mut remarks = Vec::new();
    let mut warnings = Vec::new();
    let (seg, segment_ends, reading, holds) = if cfg.segments.segmenter
        == crate::inference::Segmenter::Rests
    {
        let (m, ends, end_only) = motions::segment(demo, &prof, &[], &noise);
        remarks.push(format!(
            "rests segmenter: {} rest(s); controllers are the moves between them",
            prof.rests.len()
        ));
        name_end_symbols(demo, &m, &end_only, &mut remarks);
        (m, ends, Reading::Rests, rest_spans(&prof))
    } else {
        let seg = segments::segment(
            demo,
            &dips,
            &noise,
            &settings,
            tell.part(0.0, GROUPING_SHARE),
        );
        let (seg, ends, reading, holds, end_only) =
            choose_reading(demo, &prof, seg, &noise, &mut remarks, &mut warnings);
        tell.done(GROUPING_SHARE);
        match grasps::anchor(demo, &prof, &seg, &ends, &noise) {
            Some(a) => {
                let opens = a.events.iter().filter(|e| e.opens).count();
                remarks.push(format!(
                        "gripper: {} event(s) ({opens} open, {} close; a turn of at least {:.0}% of the gripper's travel here), each the start of a \
                         controller ({} added to the {} reading's cuts); of its cuts, {} within a move (the arm neither slowed nor switched there) \
                         and {} correcting the arm's move before them (the move out under {:.0}% of the move in) are left out: {} controller(s)",
                        a.events.len(),
                        a.events.len() - opens,
                        100.0 * grasps::EVENT_SHARE,
                        a.added,
                        reading.name(),
                        a.mid_move,
                        a.corrections,
                        100.0 * visits::CORRECTION_SHARE,
                        a.segmentation.starts.len(),
                    ));
                name_end_symbols(demo, &a.segmentation, &a.end_only, &mut remarks);
                (a.segmentation, a.ends, reading, holds)
            }
            None => {
                if !end_only.is_empty() {
                    name_end_symbols(demo, &seg, &end_only, &mut remarks);
                }
                (seg, ends, reading, holds)
            }
        }
    };
    let n = demo.len();
    let ends: Vec<usize> = seg
        .starts
        .iter()
        .skip(1)
        .copied()
        .chain(std::iter::once(n))
        .collect();
    // The clearest moment of each segment: its N_eff peak.
    let peaks: Vec<usize> = seg
        .starts
        .iter()
        .zip(&ends)
        .map(|(&a, &b)| {
            // Without a filter (change-point segmentation) there is no N_eff: the start.
            (a..b.min(smoothed.len()))
                .max_by(|&x, &y| smoothed[x].total_cmp(&smoothed[y]).then(y.cmp(&x)))
                .unwrap_or(a)
        })
        .collect();
    let controllers: Vec<Controller> = seg
        .goals
        .iter()
        .zip(&seg.gains)
        .map(|(g, &k)| Controller {
            goal: g.clone(),
            gain: k,
        })
        .collect();
    let k = seg.label_goals.len();
    let centroids = (0..k)
        .map(|c| {
            let gains: Vec<f64> = seg
                .labels
                .iter()
                .zip(&seg.gains)
                .filter(|(l, _)| **l == c)
                .map(|(_, g)| *g)
                .collect();
            Controller {
                goal: seg.label_goals[c].clone(),
                gain: gains.iter().sum::<f64>() / gains.len().max(1) as f64,
            }
        })
        .collect();
    let peak_labels = seg.labels.clone();
    let mut trace = Vec::new();
    let mut trace_peaks = Vec::new();
    let mut boundaries = Vec::new();
    for (i, &l) in peak_labels.iter().enumerate() {
        if trace.last() != Some(&l) {
            if i > 0 {
                boundaries.push(seg.starts[i]);
            }
            trace.push(l);
            trace_peaks.push(i);
        }
    }
    let repeats = vec![peak_labels.windows(2).filter(|w| w[0] == w[1]).count()];
    Ok(Symbols {
        dips,
        peaks,
        controllers,
        clustering: Clustering {
            k,
            inertia: vec![],
            repeats,
            labels: peak_labels.clone(),
            centroids,
        },
        peak_labels,
        trace,
        trace_peaks,
        boundaries,
        method: SymbolMethod::Segments,
        segmentation: Some(seg),
        segment_ends,
        reading,
        holds,
        remarks,
        warnings,
    })
}

fn rest_spans(prof: &motions::MotionProfile) -> Vec<(usize, usize)> {
    prof.rests.iter().map(|r| (r.start, r.end)).collect()
}

/// Say which symbols move only the end joints (a gripper) and whether they open or close
/// it: towards the low end of the joint's travel in the demo is "closing" (fingers and
/// gripper joints close towards their lower limit in the descriptions we know).
fn name_end_symbols(
    demo: &Demo,
    seg: &segments::Segmentation,
    end_only: &[bool],
    remarks: &mut Vec<String>,
) {
    let arm = demo.arm_dof().min(demo.dof());
    for (label, goal) in seg.label_goals.iter().enumerate() {
        let members: Vec<usize> = (0..seg.labels.len())
            .filter(|&i| seg.labels[i] == label)
            .collect();
        if members.is_empty() || !members.iter().all(|&i| end_only[i]) {
            continue;
        }
        for j in arm..demo.dof() {
            let (lo, hi) = (0..demo.len())
                .map(|t| demo.position(t)[j])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(x), b.max(x))
                });
            let what = if goal[j] < 0.5 * (lo + hi) {
                "close"
            } else {
                "open"
            };
            remarks.push(format!(
                "symbol {label}: {what} the gripper ({} to {:.3}, the {} end of its travel here) while the arm holds still",
                demo.joint_names[j],
                goal[j],
                if what == "close" { "low" } else { "high" }
            ));
        }
    }
}

/// Where the arm held (samples `start..end`), and per segment whether only end joints
/// moved in it (empty where the reading does not say).
type Holds = Vec<(usize, usize)>;
type EndOnly = Vec<bool>;

/// The proportional model makes at least this many controllers per move between rests
/// before the moves are taken as the controllers.
pub const OVERSPLIT: usize = 2;

/// The proportional segmentation, or the motions between rests when the arm comes to
/// rest between its moves (the rests then account for most switches).
fn choose_reading(
    demo: &Demo,
    prof: &motions::MotionProfile,
    seg: segments::Segmentation,
    noise: &[f64],
    remarks: &mut Vec<String>,
    warnings: &mut Vec<String>,
) -> (
    segments::Segmentation,
    Vec<motions::SegmentEnd>,
    Reading,
    Holds,
    EndOnly,
) {
    let proportional = seg.starts.len();
    let inner_rests = prof.departures(demo.len()).len();
    // A person's motion (or a planner's): the arm slows at each goal, and each move
    // gathers speed smoothly; a proportional controller's velocity jumps at its switch.
    let trace_len = |labels: &[usize]| 1 + labels.windows(2).filter(|w| w[0] != w[1]).count();
    if let Some(v) = visits::read(demo, prof, noise) {
        let boundaries = v.arm_boundaries;
        // Where the proportional model explains the log move for move, its reading stands.
        let agree = trace_len(&v.segmentation.labels) == trace_len(&seg.labels);
        if v.rise >= visits::RISE_SHARE && v.jumps * 2 < boundaries && !agree {
            let holds = v
                .ends
                .iter()
                .filter(|e| **e == motions::SegmentEnd::Rest)
                .count();
            remarks.push(format!(
                "motion: the arm slows down between its moves, its velocity does not jump there ({} of {boundaries} arm moves) and \
                 a move takes {:.0}% of its time to reach most of its speed (median; a proportional controller's switch makes both \
                 at once), so the log is read as visits to goals: {} visit(s), {holds} ending \
                 in a hold and {} passing through a waypoint, {} slow-down(s) taken as corrections within a visit, each goal where \
                 the arm dwelt; speeds read over ±{:.0} ms (a hand's tremor cycle); the proportional model alone made {proportional} \
                 controller(s)",
                boundaries - v.jumps,
                100.0 * v.rise,
                v.ends.len(),
                v.ends.len() - holds,
                v.corrections,
                1000.0 * v.half_window as f64 * prof.sample_interval,
            ));
            return (
                v.segmentation,
                v.ends,
                Reading::Visits,
                v.dwells,
                v.end_only,
            );
        }
    }
    if inner_rests >= 1 {
        let (m, ends, end_only) = motions::segment(demo, prof, &seg.starts, noise);
        let at_rest = ends
            .iter()
            .filter(|e| **e != motions::SegmentEnd::Switch)
            .count();
        // Proportional control slows to a near stop at its goal too; what tells a
        // trajectory controller is that the proportional model cuts its moves into many
        // controllers (the paper's model fits a proportional demonstrator move for move).
        if at_rest * 2 >= ends.len() && proportional >= OVERSPLIT * ends.len() {
            remarks.push(format!(
                "motion: the arm comes to rest (or stops) {} time(s) between moves, so each move with the rest after it is one controller, \
                 its goal where the arm rested ({} controller(s), {} of them switching on the fly where the velocity jumps); \
                 the proportional model alone made {proportional} controller(s)",
                inner_rests,
                ends.len(),
                ends.len() - at_rest
            ));
            {
                remarks.push(format!(
                    "motion: {:.1} proportional controllers per move: the moves' speed profiles are not proportional control \
                     (a trajectory controller or planner); the goals above are where each move came to rest",
                    proportional as f64 / ends.len() as f64
                ));
            }
            return (m, ends, Reading::Rests, rest_spans(prof), end_only);
        }
    }
    // No rests to anchor the moves: say so when the switches found look smooth (a planner
    // that never stops), since the proportional reading may then split moves.
    let smooth = seg
        .starts
        .iter()
        .skip(1)
        .filter(|&&c| !motions::velocity_jumps(demo, prof, c))
        .count();
    if proportional > 4 && smooth * 2 > proportional {
        warnings.push(format!(
            "{smooth} of the {} switches found show no jump in velocity: the motion may come from a trajectory controller whose moves do not \
             come to rest, and the proportional model may split such moves into several controllers",
            proportional - 1
        ));
    }
    (
        fold_initial_rest(demo, prof, seg),
        vec![],
        Reading::Proportional,
        vec![],
        vec![],
    )
}

/// A demonstration that starts at rest (a park pose) before its first move: the rest
/// belongs to the first move, as in the other readings, rather than being a controller
/// that holds the start pose.
fn fold_initial_rest(
    demo: &Demo,
    prof: &motions::MotionProfile,
    mut seg: segments::Segmentation,
) -> segments::Segmentation {
    let margin = demo.velocity_half_window.max(1) + prof.half_window + 2;
    let Some(rest) = prof.rests.first().filter(|r| prof.is_initial(r)) else {
        return seg;
    };
    if seg.starts.len() < 3 || seg.starts[1] > rest.end + margin {
        return seg;
    }
    seg.starts.remove(1);
    seg.gains.remove(0);
    seg.goals.remove(0);
    let gone = seg.labels.remove(0);
    if !seg.labels.contains(&gone) {
        seg.label_goals.remove(gone);
        for l in seg.labels.iter_mut() {
            if *l > gone {
                *l -= 1;
            }
        }
    }
    // Labels stay in order of first appearance.
    let (labels, order) = motions::by_first_appearance(&seg.labels);
    seg.label_goals = order.iter().map(|&l| seg.label_goals[l].clone()).collect();
    seg.labels = labels;
    seg
}

fn extract_paper(
    reports: &[StepReport],
    sample_interval: f64,
    cfg: &Config,
    seed: u64,
) -> Result<Symbols> {
    let n_eff: Vec<f64> = reports.iter().map(|r| r.n_eff).collect();
    let to_samples = |s: f64| ((s / sample_interval).round() as usize).max(1);
    let smoothed = smooth(&n_eff, to_samples(cfg.peaks.smoothing_seconds));
    let separation = to_samples(cfg.peaks.min_separation_seconds);
    // Dips last a sample or two: find them on the raw series. Peaks on the smoothed one,
    // so that the one-sample spike of a freshly resampled (degenerate) cloud right after
    // a dip does not pass for a clear controller.
    let dips = find_dips(
        &n_eff,
        cfg.peaks.dip_fraction * cfg.particles as f64,
        separation,
    );
    let n_particles = cfg.particles as f64;
    let peaks = peaks_between(
        &smoothed,
        &n_eff,
        &dips,
        separation / 2,
        cfg.peaks.min_prominence * n_particles,
    );
    let controllers: Vec<Controller> = peaks.iter().map(|&t| reports[t].map.clone()).collect();
    let clustering = cluster_controllers(&controllers, &cfg.clustering, seed)?;
    let peak_labels = clustering.labels.clone();
    let mut trace = Vec::new();
    let mut trace_peaks = Vec::new();
    for (i, &l) in peak_labels.iter().enumerate() {
        if trace.last() != Some(&l) {
            trace.push(l);
            trace_peaks.push(i);
        }
    }
    let boundaries = trace_peaks
        .windows(2)
        .map(|w| {
            let (a, b) = (peaks[w[1] - 1], peaks[w[1]]);
            // The lowest dip between the two peaks (there is one unless a short interval
            // was skipped).
            dips.iter()
                .copied()
                .filter(|&d| d > a && d < b)
                .min_by(|&x, &y| n_eff[x].total_cmp(&n_eff[y]))
                .unwrap_or_else(|| {
                    (a..=b)
                        .min_by(|&x, &y| smoothed[x].total_cmp(&smoothed[y]))
                        .unwrap_or(a)
                })
        })
        .collect();
    Ok(Symbols {
        dips,
        peaks,
        controllers,
        clustering,
        peak_labels,
        trace,
        trace_peaks,
        boundaries,
        method: SymbolMethod::Paper,
        segmentation: None,
        segment_ends: vec![],
        reading: Reading::Paper,
        holds: vec![],
        remarks: vec![],
        warnings: vec![],
    })
}
