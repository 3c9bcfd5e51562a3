//! Synthesis: the induced program run in the simulator on a scene, each symbol's goal
//! read once off the scene's image by its grounding and reached with
//! the proportional law and the symbol's inferred gain; and, for comparison, the
//! end-to-end network driving the arm alone. Also the projection-error test of the
//! grounding networks on rearranged scenes.

mod scenes;

use super::{goal_pixel, Grounding};
use crate::robot::RobotModel;
use crate::sim::{self, Recording, Scene, TruthSample};
use anyhow::{bail, Result};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
pub use scenes::{demo_scene, rearranged_scene, scene_under, symbol_objects, SceneCondition};

/// A reading is clear when no link of the arm passes within this of the camera's line of
/// sight to the object: the arm's thickness ([`super::view::LINK_RADIUS_M`]) and a little
/// over the half-size of a tabletop object.
const NEAR_SIGHT_M: f64 = super::view::LINK_RADIUS_M + 0.05;

/// What a reading says when two objects look like a symbol's.
pub const AMBIGUOUS: &str = "two objects look like its object";

/// Sample rate of executions, and a camera frame every this many samples.
pub const RATE_HZ: f64 = 100.0;
pub const IMAGE_EVERY: usize = 3;
/// A move ends when the arm is this close to its goal (joint-space norm) or after this long.
const ARRIVED: f64 = sim::SWITCH_RADIUS;
const MOVE_LIMIT_S: f64 = 8.0;
/// A visit: the tool within this distance of an object's hover point (objects are at
/// least 12 cm apart, so the nearest object within it is unambiguous).
pub const VISIT_RADIUS_M: f64 = 0.06;

/// Every symbol's goal in one scene, read once and held for every visit (the objects do
/// not move). A symbol whose object the arm hides in one view, or shows only in part, is
/// read from a clearer one.
pub struct SceneGoals {
    pub goals: Vec<Option<Vec<f64>>>,
    /// How much of each object showed in the view its goal was read from (keypoint
    /// grounding), and whether the arm was clear of the line of sight to it there.
    shares: Vec<Option<f64>>,
    clear: Vec<bool>,
    /// Why each symbol was not read, view by view.
    pub missing: Vec<Vec<String>>,
    /// Symbols two objects looked like in some view: never read.
    ambiguous: Vec<bool>,
    /// The views taken, by name.
    pub views: Vec<String>,
}

impl SceneGoals {
    pub fn new(symbols: usize) -> Self {
        SceneGoals {
            goals: vec![None; symbols],
            shares: vec![None; symbols],
            clear: vec![false; symbols],
            missing: vec![Vec::new(); symbols],
            ambiguous: vec![false; symbols],
            views: Vec::new(),
        }
    }

    pub fn complete(&self) -> bool {
        self.goals.iter().all(Option::is_some)
    }

    /// Every goal read from a view in which the arm was clear of its object.
    pub fn all_clear(&self) -> bool {
        self.clear.iter().all(|&c| c)
    }

    /// Whether another view could still read symbol `s`.
    fn unread(&self, s: usize) -> bool {
        self.goals.get(s).is_some_and(Option::is_none) && !self.ambiguous[s]
    }

    /// The symbols not yet read from a clear view.
    pub fn unclear(&self) -> Vec<usize> {
        (0..self.clear.len()).filter(|&s| !self.clear[s]).collect()
    }

    /// Look at the scene with the arm at `q` (the view called `view`) and read every goal
    /// not yet read clearly; a reading that shows more of its object replaces one that
    /// showed less. A view that shows two objects like a symbol's makes it ambiguous, however
    /// clearly it was read before: the other one may have been hidden.
    pub fn look(
        &mut self,
        view: &str,
        robot: &RobotModel,
        scene: &Scene,
        grounding: &Grounding,
        q: &[f64],
    ) -> Result<()> {
        self.views.push(view.to_string());
        let readings =
            grounding.readings(robot, &scene.camera, &sim::render_scene(robot, scene, q))?;
        let cam = &scene.camera;
        let eye = cam.optical_in_base.translation.vector;
        for (s, r) in readings.into_iter().enumerate().take(self.goals.len()) {
            if r.ambiguous && !self.ambiguous[s] {
                self.ambiguous[s] = true;
                self.goals[s] = None;
                self.missing[s] = vec![format!(
                    "{view}: {}",
                    r.not_found.as_deref().unwrap_or_default()
                )];
            }
            if self.clear[s] || self.ambiguous[s] {
                continue;
            }
            if let Some(why) = r.not_found {
                self.missing[s].push(format!("{view}: {why}"));
                continue;
            }
            // Clear unless the arm passes near the line of sight to the object (it may
            // hide part of it, and the centre of the part that shows is biased).
            let clear = r
                .object_pixel
                .and_then(|(u, v)| cam.pixel_on_plane(u, v, scene.table_height))
                .is_none_or(|p| !super::view::arm_near_sight(robot, q, eye, p, NEAR_SIGHT_M));
            let better = match (r.share, self.shares[s]) {
                _ if self.goals[s].is_none() || clear => true,
                (Some(now), Some(before)) => now > before,
                _ => false,
            };
            if better {
                self.clear[s] = clear;
                self.goals[s] = Some(r.goal);
                self.shares[s] = r.share;
            }
        }
        Ok(())
    }

    /// Whether the look pose is worth a move: home left a symbol unclear, or the arm at home
    /// hides more of the table than at the look pose (an object it hides, a second one
    /// like a symbol's, would go unseen).
    pub fn needs_look(&self, pose: &super::view::LookPose) -> bool {
        !self.all_clear() || pose.hidden_at_home > pose.hidden + super::view::HIDDEN_WORTH_A_LOOK
    }

    /// Symbol `s`'s goal, or an [`UnreadGoal`] naming it and the views tried.
    pub fn goal(&self, s: usize, method: &str) -> Result<&[f64]> {
        match self.goals.get(s) {
            Some(Some(g)) => Ok(g),
            Some(None) => Err(UnreadGoal {
                ambiguous: self.ambiguous[s],
                message: format!(
                    "{method} grounding: symbol {s} was not read in any of {} view(s): {}",
                    self.views.len(),
                    self.missing[s].join("; ")
                ),
            }
            .into()),
            None => bail!("no grounded goal for symbol {s}"),
        }
    }

    /// Look from home and, where that leaves a symbol unread or partly seen, from the
    /// look pose; then from each goal already read (the arm goes there anyway), until
    /// every goal is read or the views run out.
    pub fn read(robot: &RobotModel, scene: &Scene, grounding: &Grounding) -> Result<Self> {
        let mut g = SceneGoals::new(grounding.symbols());
        g.look("home", robot, scene, grounding, &scene.home)?;
        let pose = look_pose_of(robot, scene);
        if g.needs_look(&pose) {
            g.look("the look pose", robot, scene, grounding, &pose.q)?;
        }
        let mut tried = 0;
        while (0..g.goals.len()).any(|s| g.unread(s)) {
            let Some(q) = g.goals.iter().flatten().nth(tried).cloned() else {
                break;
            };
            g.look(
                &format!("the goal of symbol {tried}"),
                robot,
                scene,
                grounding,
                &q,
            )?;
            tried += 1;
        }
        Ok(g)
    }
}

/// A symbol's goal read in no view; `ambiguous` when two objects looked like its object
/// (the executor refused to guess), rather than it not being found.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct UnreadGoal {
    pub ambiguous: bool,
    pub message: String,
}

/// The look pose for a scene's robot, camera and table.
pub fn look_pose_of(robot: &RobotModel, scene: &Scene) -> super::view::LookPose {
    super::view::look_pose(robot, &scene.camera, scene.table_height, &scene.home)
}

/// The executor's move to its look pose and back home, before the program: not the
/// program's controllers, so an explanation of the execution starts after it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct LookMove {
    /// Seconds from the log's start to where the arm was back home.
    pub until_s: f64,
    pub samples: usize,
    pub pose: super::view::LookPose,
    /// The symbols not read clearly at home (not found, or the arm near the line of sight
    /// to the object).
    pub unclear_at_home: Vec<usize>,
}

/// Projection error of each symbol's goal as read on one scene (by [`SceneGoals::read`]),
/// pixels; NaN for a symbol not found in any view.
pub fn projection_errors(
    robot: &RobotModel,
    scene: &Scene,
    grounding: &Grounding,
    objects: &[usize],
) -> Result<Vec<f64>> {
    let cam = &scene.camera;
    let read = SceneGoals::read(robot, scene, grounding)?;
    read.goals
        .iter()
        .zip(objects)
        .map(|(g, &o)| {
            let Some(g) = g else { return Ok(f64::NAN) };
            let p = goal_pixel(robot, cam, g)
                .ok_or_else(|| anyhow::anyhow!("predicted goal behind the camera"))?;
            let t = goal_pixel(robot, cam, &scene.objects[o].goal)
                .ok_or_else(|| anyhow::anyhow!("true goal behind the camera"))?;
            Ok(((p.0 - t.0).powi(2) + (p.1 - t.1).powi(2)).sqrt())
        })
        .collect()
}

/// Rearranged test scenes of the projection-error study: seeds from 1000, apart from the
/// executions' 1..N.
pub const STUDY_SEED0: u64 = 1000;

/// Projection errors of each grounding's goals on `scenes` rearranged scenes: by
/// grounding, by symbol, one error per scene (pixels); `progress(done, total)`.
pub fn projection_study(
    robot: &RobotModel,
    groundings: &[Grounding],
    objects: &[usize],
    scenes: usize,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<Vec<Vec<f64>>>> {
    let mut out: Vec<Vec<Vec<f64>>> = groundings
        .iter()
        .map(|g| vec![Vec::with_capacity(scenes); g.symbols()])
        .collect();
    for i in 0..scenes {
        let scene = rearranged_scene(robot, STUDY_SEED0 + i as u64);
        for (g, errs) in groundings.iter().zip(out.iter_mut()) {
            for (s, e) in projection_errors(robot, &scene, g, objects)?
                .into_iter()
                .enumerate()
            {
                errs[s].push(e);
            }
        }
        progress(i + 1, scenes);
    }
    Ok(out)
}

/// How an execution went.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Outcome {
    pub method: String,
    /// Objects the program means to visit, in order.
    pub intended: Vec<usize>,
    /// Objects the arm visited, in order (consecutive repeats merged).
    pub visited: Vec<usize>,
    pub success: bool,
    /// Mean distance from where each move ended to its intended object's goal (tool frame).
    pub reach_error_m: f64,
    /// That distance for each move, metres (empty for the end-to-end network, which has no
    /// moves of its own). A move ends, as the demonstrator's do, once within the switching
    /// radius of its goal, so this is at least the few centimetres that radius leaves.
    pub reach_errors_m: Vec<f64>,
    /// For each move, metres from its goal's tool position to its object's true goal's:
    /// how precisely the grounding placed the goal.
    pub goal_errors_m: Vec<f64>,
    pub samples: usize,
    pub seconds: f64,
    /// The move to the look pose before the program, when home did not show every object
    /// clearly.
    pub look: Option<LookMove>,
}

/// Moves that reached the object they were meant for, in order.
fn moves_right(visited: &[usize], intended: &[usize]) -> usize {
    visited.iter().zip(intended).filter(|(a, b)| a == b).count()
}

/// An execution's outcome as its log keeps it (the scene record's `execution`).
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(default)]
pub struct LoggedExecution {
    pub method: String,
    pub intended: Vec<usize>,
    pub visited: Vec<usize>,
    pub success: bool,
    pub reach_errors_m: Vec<f64>,
    pub goal_errors_m: Vec<f64>,
    pub look: Option<LookMove>,
}

impl LoggedExecution {
    /// The outcome of the execution a log records, if it is one.
    pub fn of(demo: &crate::log::Demo) -> Option<Self> {
        serde_json::from_value(demo.scene.as_ref()?.get("execution")?.clone()).ok()
    }

    /// One line: moves right, goal and reach errors.
    pub fn summary(&self) -> String {
        let right = moves_right(&self.visited, &self.intended);
        let mut s = format!(
            "executed ({}): {right}/{} moves reached their objects",
            self.method,
            self.intended.len()
        );
        for (name, e) in [
            ("goal error", &self.goal_errors_m),
            ("reach error", &self.reach_errors_m),
        ] {
            let (m, w) = Tally::median_worst(e);
            if m.is_finite() {
                s += &format!(", {name} {:.1} cm (worst {:.1})", 100.0 * m, 100.0 * w);
            }
        }
        if let Some(look) = &self.look {
            s += &format!(
                ", goals read from the look pose (its move ends at {:.1} s)",
                look.until_s
            );
        }
        s
    }
}

impl Outcome {
    /// Moves that reached the object they were meant for, in order.
    pub fn moves_right(&self) -> usize {
        moves_right(&self.visited, &self.intended)
    }
}

/// One method's results over many scenes.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Tally {
    pub method: String,
    pub scenes: usize,
    /// Scenes where every move reached its object (the objects visited in the program's
    /// order, nothing else).
    pub scenes_ok: usize,
    pub moves: usize,
    pub moves_right: usize,
    /// Scenes whose goals could not be read (a symbol not found): every move counts wrong.
    pub scenes_unread: usize,
    /// Of those, scenes where two objects looked like one symbol's, so the executor said
    /// it could not tell which one the program means rather than guess.
    pub scenes_ambiguous: usize,
    /// Scenes where, at home, the arm was near the camera's line of sight to an object, so
    /// the arm moved to the look pose first.
    pub scenes_looked: usize,
    /// Why each unread scene was unread (its seed and the error).
    pub unread: Vec<(u64, String)>,
    pub reach_errors_m: Vec<f64>,
    pub goal_errors_m: Vec<f64>,
}

impl Tally {
    pub fn new(method: &str) -> Self {
        Tally {
            method: method.into(),
            scenes: 0,
            scenes_ok: 0,
            moves: 0,
            moves_right: 0,
            scenes_unread: 0,
            scenes_ambiguous: 0,
            scenes_looked: 0,
            unread: vec![],
            reach_errors_m: vec![],
            goal_errors_m: vec![],
        }
    }
    pub fn add(&mut self, o: &Outcome) {
        self.scenes += 1;
        self.scenes_ok += o.success as usize;
        self.moves += o.intended.len();
        self.moves_right += o.moves_right();
        self.scenes_looked += o.look.is_some() as usize;
        self.reach_errors_m
            .extend(o.reach_errors_m.iter().copied().filter(|x| x.is_finite()));
        self.goal_errors_m
            .extend(o.goal_errors_m.iter().copied().filter(|x| x.is_finite()));
    }
    /// A scene whose goals could not be read, and why (`error` from [`run_grounded`]).
    pub fn add_unread(&mut self, moves: usize, seed: u64, error: &anyhow::Error) {
        let why = format!("{error:#}");
        self.scenes += 1;
        self.scenes_unread += 1;
        self.scenes_ambiguous += error
            .downcast_ref::<UnreadGoal>()
            .is_some_and(|u| u.ambiguous) as usize;
        self.moves += moves;
        self.unread.push((seed, why));
    }
    /// (median, worst) of per-move errors; NaN when there are none.
    pub fn median_worst(errors: &[f64]) -> (f64, f64) {
        if errors.is_empty() {
            return (f64::NAN, f64::NAN);
        }
        (
            super::BoxStats::of(errors).median,
            errors.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    }
}

/// Whether two symbol traces are the same up to a one-to-one relabelling.
pub fn same_program(a: &[usize], b: &[usize]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let (mut ab, mut ba) = (
        std::collections::HashMap::new(),
        std::collections::HashMap::new(),
    );
    a.iter()
        .zip(b)
        .all(|(x, y)| *ab.entry(x).or_insert(y) == y && *ba.entry(y).or_insert(x) == x)
}

/// A recording under construction. Sensors are noisy as in the simulator's demos (seeded),
/// so the log reads like a recorded one and the filter's noise scales are derived from it.
struct Recorder {
    rec: Recording,
    t: usize,
    rng: Xoshiro256PlusPlus,
}

impl Recorder {
    fn new(robot: &RobotModel) -> Self {
        Recorder {
            rec: Recording::empty(
                robot.joint_names(),
                vec![],
                vec![],
                (0..robot.dof()).collect(),
            ),
            t: 0,
            rng: Xoshiro256PlusPlus::seed_from_u64(0xe8ec),
        }
    }
    fn push(&mut self, q: &[f64], u: &[f64], segment: usize, object: usize, gain: f64) {
        use rand_distr::{Distribution, Normal};
        let (pn, vn) = (
            Normal::new(0.0, sim::POSITION_NOISE).unwrap(),
            Normal::new(0.0, sim::VELOCITY_NOISE).unwrap(),
        );
        self.rec
            .stamps_ns
            .push((self.t as f64 * 1e9 / RATE_HZ).round() as u64);
        let noisy_q: Vec<f64> = q.iter().map(|x| x + pn.sample(&mut self.rng)).collect();
        let noisy_u: Vec<f64> = u.iter().map(|x| x + vn.sample(&mut self.rng)).collect();
        self.rec.positions.push(noisy_q);
        self.rec.velocities.push(noisy_u);
        self.rec.truth.push(TruthSample {
            sample: self.t,
            segment,
            object,
            gain,
        });
        if self.t.is_multiple_of(IMAGE_EVERY) {
            self.rec.frames.push((self.t, q.to_vec()));
        }
        self.t += 1;
    }
}

/// The object whose hover point the tool is within reach of, if any.
fn near_object(robot: &RobotModel, scene: &Scene, q: &[f64]) -> Option<usize> {
    let p = robot.chain.tool_position(q);
    scene
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| (i, (robot.chain.tool_position(&o.goal) - p).norm()))
        .filter(|(_, d)| *d < VISIT_RADIUS_M)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

fn merged(v: impl IntoIterator<Item = usize>) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::new();
    for x in v {
        if out.last() != Some(&x) {
            out.push(x);
        }
    }
    out
}

/// Run the program's trace on `scene` with each symbol's goal read once by `grounding`
/// and its inferred gain. Goals are read from home; where the arm there is near the
/// camera's line of sight to an object (or hides it), the arm first moves to the look
/// pose ([`super::view::look_pose`]) and reads them there (the move is recorded as the
/// executor's, [`LookMove`]); a symbol still unread is read from wherever the arm is when
/// the program first needs it. A symbol not read in any view is an error naming it and
/// the views tried.
pub fn run_grounded(
    robot: &RobotModel,
    scene: &Scene,
    trace: &[usize],
    gains: &[f64],
    grounding: &Grounding,
    objects: &[usize],
) -> Result<(Recording, Outcome)> {
    let method = grounding.method().name();
    let mut goals = SceneGoals::new(grounding.symbols());
    goals.look("home", robot, scene, grounding, &scene.home)?;
    let t0 = std::time::Instant::now();
    let mut q = scene.home.clone();
    let mut rec = Recorder::new(robot);
    let mut visited = Vec::new();
    let mut reach = Vec::new();
    let mut goal_err = Vec::new();
    let mut look = None;
    let pose = look_pose_of(robot, scene);
    if goals.needs_look(&pose) {
        let mut sorted = gains.to_vec();
        sorted.sort_by(|a, b| a.total_cmp(b));
        let k = sorted.get(sorted.len() / 2).copied().unwrap_or(2.0);
        // Labelled as no object's: the look is the executor's, not the program's. The arm
        // goes back home after it, so the program starts where the demo's did.
        drive(
            robot,
            &mut rec,
            &mut q,
            &pose.q,
            (k, ARRIVED),
            0,
            scene.objects.len(),
        );
        let unclear_at_home = goals.unclear();
        goals.look("the look pose", robot, scene, grounding, &q)?;
        // Settled at home as the demo started there, not only within switching distance.
        let home = (k, 0.1 * ARRIVED);
        drive(
            robot,
            &mut rec,
            &mut q,
            &scene.home,
            home,
            1,
            scene.objects.len() + 1,
        );
        look = Some(LookMove {
            until_s: rec.t as f64 / RATE_HZ,
            samples: rec.t,
            pose,
            unclear_at_home,
        });
    }
    let first_segment = if look.is_some() { 2 } else { 0 };
    for (i, &s) in trace.iter().enumerate() {
        let segment = first_segment + i;
        if goals.unread(s) {
            goals.look(
                &format!("the arm before move {i}"),
                robot,
                scene,
                grounding,
                &q,
            )?;
        }
        let goal = goals.goal(s, method)?.to_vec();
        let k = gains.get(s).copied().unwrap_or(2.0);
        drive(
            robot,
            &mut rec,
            &mut q,
            &goal,
            (k, ARRIVED),
            segment,
            objects.get(s).copied().unwrap_or(0),
        );
        visited.push(near_object(robot, scene, &q).unwrap_or(usize::MAX));
        if let Some(o) = objects.get(s).and_then(|&o| scene.objects.get(o)) {
            reach.push((robot.chain.tool_position(&o.goal) - robot.chain.tool_position(&q)).norm());
            goal_err.push(
                (robot.chain.tool_position(&o.goal) - robot.chain.tool_position(&goal)).norm(),
            );
        }
    }
    let intended: Vec<usize> = trace
        .iter()
        .map(|&s| objects.get(s).copied().unwrap_or(usize::MAX))
        .collect();
    rec.rec.visits = visited.clone();
    let outcome = Outcome {
        method: method.into(),
        success: visited == intended,
        reach_error_m: reach.iter().sum::<f64>() / reach.len().max(1) as f64,
        reach_errors_m: reach,
        goal_errors_m: goal_err,
        intended,
        visited,
        samples: rec.t,
        seconds: t0.elapsed().as_secs_f64(),
        look,
    };
    rec.rec.execution = serde_json::to_value(&outcome).ok();
    Ok((rec.rec, outcome))
}

/// Drive the arm from `q` to `goal` with the proportional law u = k (goal - q), recording
/// each sample as `segment` towards `object`, until it is within `arrived` of the goal
/// (joint-space norm) or the move's time runs out.
fn drive(
    robot: &RobotModel,
    rec: &mut Recorder,
    q: &mut [f64],
    goal: &[f64],
    (k, arrived): (f64, f64),
    segment: usize,
    object: usize,
) {
    let dt = 1.0 / RATE_HZ;
    let steps = (MOVE_LIMIT_S * RATE_HZ) as usize;
    for _ in 0..steps {
        let u: Vec<f64> = goal
            .iter()
            .zip(q.iter())
            .map(|(g, x)| k * (g - x))
            .collect();
        rec.push(q, &u, segment, object, k);
        for (x, v) in q.iter_mut().zip(&u) {
            *x += v * dt;
        }
        robot.chain.clamp(q);
        if sim::joint_distance(goal, q) < arrived {
            break;
        }
    }
}

/// The end-to-end network g(I, θ) → u driving the arm alone for `duration_s`.
pub fn run_end_to_end(
    robot: &RobotModel,
    scene: &Scene,
    model: &crate::attribution::Model,
    intended: &[usize],
    duration_s: f64,
) -> Result<(Recording, Outcome)> {
    let t0 = std::time::Instant::now();
    let cam = &scene.camera;
    if model.meta.joints.len() != robot.dof() {
        bail!(
            "the end-to-end network models {} joints, the robot {}",
            model.meta.joints.len(),
            robot.dof()
        );
    }
    let dt = 1.0 / RATE_HZ;
    let mut q = scene.home.clone();
    let mut rec = Recorder::new(robot);
    let mut u = vec![0.0; robot.dof()];
    let mut at: Vec<usize> = Vec::new();
    let steps = (duration_s * RATE_HZ) as usize;
    for t in 0..steps {
        if t % IMAGE_EVERY == 0 {
            let img = super::input_of(sim::render_scene(robot, scene, &q), cam.width, cam.height);
            let s = crate::attribution::INPUT_SIZE;
            let x = candle_core::Tensor::from_vec(img, (1, 3, s, s), model.device())?;
            let th: Vec<f32> = q.iter().map(|&v| v as f32).collect();
            let th = candle_core::Tensor::from_vec(
                model.theta_input(&th),
                (1, q.len()),
                model.device(),
            )?;
            let out: Vec<f32> = model.forward(&x, &th)?.flatten_all()?.to_vec1()?;
            u = out
                .iter()
                .zip(&model.meta.velocity_sd)
                .map(|(y, sd)| (y * sd) as f64)
                .collect();
        }
        let near = near_object(robot, scene, &q);
        // What happened, as ground truth: one segment per visit (an object reached and
        // nearly still at), labelled by the object.
        let segment = merged(at.iter().copied()).len();
        rec.push(
            &q,
            &u,
            segment,
            at.last().copied().unwrap_or(scene.objects.len()),
            0.0,
        );
        let speed = u.iter().map(|v| v * v).sum::<f64>().sqrt();
        if let (Some(o), true) = (near, speed < 0.15) {
            at.push(o);
        }
        for (x, v) in q.iter_mut().zip(&u) {
            *x += v * dt;
        }
        robot.chain.clamp(&mut q);
    }
    let visited = merged(at);
    let intended = merged(intended.iter().copied());
    rec.rec.visits = visited.clone();
    let outcome = Outcome {
        method: "end-to-end".into(),
        success: visited == intended,
        reach_error_m: f64::NAN,
        reach_errors_m: vec![],
        goal_errors_m: vec![],
        intended,
        visited,
        samples: rec.t,
        seconds: t0.elapsed().as_secs_f64(),
        look: None,
    };
    rec.rec.execution = serde_json::to_value(&outcome).ok();
    Ok((rec.rec, outcome))
}

/// Dynamic time warping of two joint trajectories: (mean distance along the path, joint
/// RMSE along it).
pub fn dtw(a: &[Vec<f64>], b: &[Vec<f64>]) -> (f64, f64) {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut cost = vec![f64::INFINITY; (n + 1) * (m + 1)];
    let mut len = vec![0usize; (n + 1) * (m + 1)];
    let mut sq = vec![0.0f64; (n + 1) * (m + 1)];
    cost[0] = 0.0;
    let at = |i: usize, j: usize| i * (m + 1) + j;
    for i in 1..=n {
        for j in 1..=m {
            let d2: f64 = a[i - 1]
                .iter()
                .zip(&b[j - 1])
                .map(|(x, y)| (x - y).powi(2))
                .sum();
            let d = d2.sqrt();
            let best = [at(i - 1, j - 1), at(i - 1, j), at(i, j - 1)]
                .into_iter()
                .min_by(|&x, &y| cost[x].total_cmp(&cost[y]))
                .expect("three");
            cost[at(i, j)] = cost[best] + d;
            len[at(i, j)] = len[best] + 1;
            sq[at(i, j)] = sq[best] + d2;
        }
    }
    let k = at(n, m);
    let dof = a[0].len().max(1) as f64;
    (
        cost[k] / len[k] as f64,
        (sq[k] / (len[k] as f64 * dof)).sqrt(),
    )
}
