//! Running a stored run's program in the simulator with goals read off the images by
//! grounding networks, and explaining each execution as a run of its own (`funnel
//! execute`): one scene, or a study over many rearranged scenes beside the end-to-end
//! network alone.

use super::record::{ExecutionOutcome, RunRecord};
use super::{Job, LoadedLog, PriorSpec, RunInputs};
use crate::grounding::{self, executor as ex, Grounding, Method};
use crate::log::LoadOptions;
use crate::robot::RobotModel;
use crate::sim::{self, Recording, Scene};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// Which scene to run in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SceneChoice {
    /// The demo's own scene.
    Original,
    /// A new scene under a condition, drawn from this seed.
    New(ex::SceneCondition, u64),
}

/// Which scenes a study runs in: `scenes` of them under `condition`, seeds from
/// `first_seed` on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StudyPlan {
    pub condition: ex::SceneCondition,
    pub scenes: usize,
    pub first_seed: u64,
}

/// A stored run ready to execute: its program, its symbols' objects and gains, the
/// groundings, and the settings its executions are explained with.
pub struct Executor {
    robot: RobotModel,
    record: RunRecord,
    demo: LoadedLog,
    groundings: Vec<Grounding>,
    objects: Vec<usize>,
    trace: Vec<usize>,
    gains: Vec<f64>,
    original: Scene,
    inputs: RunInputs,
    scratch: PathBuf,
    grounding_dir: PathBuf,
}

/// One execution, explained.
#[derive(Debug, serde::Serialize)]
pub struct Execution {
    pub method: &'static str,
    pub scene_seed: Option<u64>,
    pub outcome: ex::Outcome,
    pub execute_s: f64,
    pub execute_and_explain_s: f64,
    pub log: PathBuf,
    pub session: String,
    pub same_program: bool,
    pub k_demo: usize,
    pub k_executed: usize,
    pub program_instructions: usize,
    /// In the demo's own scene: how close the execution's path is to the demo's.
    pub fidelity: Option<Fidelity>,
    #[serde(skip)]
    pub explained: RunRecord,
}

#[derive(Debug, serde::Serialize)]
pub struct Fidelity {
    pub dtw_mean_rad: f64,
    pub joint_rmse_rad: f64,
    pub demo_program: String,
    pub executed_program: String,
}

/// Success over many new scenes, per grounding and for the end-to-end network.
#[derive(Debug, serde::Serialize)]
pub struct SceneStudy {
    pub condition: ex::SceneCondition,
    pub first_seed: u64,
    pub scenes: usize,
    pub methods: Vec<ex::Tally>,
    pub seconds_per_scene: f64,
}

impl Executor {
    /// `record` and the log it explained (read with [`LoadedLog::read`], checked to be the
    /// same bytes), and the groundings from `grounding_dir`.
    pub fn new(record: RunRecord, demo: LoadedLog, grounding_dir: &Path) -> Result<Self> {
        grounding::check_supported(&demo.demo)?;
        let goals = record.symbols_to_ground().goals;
        let groundings = grounding::load_groundings(grounding_dir)?;
        for g in &groundings {
            if g.symbols() != goals.len() {
                bail!(
                    "{}: the {} grounding has {} symbols, run {} has {}",
                    grounding_dir.display(),
                    g.method().name(),
                    g.symbols(),
                    record.id,
                    goals.len()
                );
            }
        }
        let original = ex::demo_scene(&demo.demo)?;
        let objects = ex::symbol_objects(&original, &goals);
        let trace = crate::program::expand(&record.program);
        let mut clusters = record.clusters.clone();
        clusters.sort_by_key(|c| c.cluster);
        let gains = clusters.iter().map(|c| c.gain).collect();
        // Executions are explained with the demo run's own settings and the baseline prior.
        let cfg = crate::inference::Config::from_toml_str(&record.spec.config_toml)
            .with_context(|| format!("run {}'s stored configuration", record.id))?;
        let inputs = RunInputs::new(PriorSpec::Baseline, cfg, 0, record.spec.tolerance)
            .with_context(|| format!("run {}'s stored configuration", record.id))?;
        let scratch = std::env::temp_dir().join(format!("funnel-execute-{}", std::process::id()));
        std::fs::create_dir_all(&scratch)
            .with_context(|| format!("cannot create {}", scratch.display()))?;
        Ok(Executor {
            robot: RobotModel::bundled_pr2_arm(),
            record,
            demo,
            groundings,
            objects,
            trace,
            gains,
            original,
            inputs,
            scratch,
            grounding_dir: grounding_dir.to_path_buf(),
        })
    }

    pub fn groundings(&self) -> &[Grounding] {
        &self.groundings
    }

    fn scene(&self, choice: SceneChoice) -> Scene {
        match choice {
            SceneChoice::Original => self.original.clone(),
            SceneChoice::New(condition, seed) => ex::scene_under(&self.robot, condition, seed),
        }
    }

    fn write(&self, rec: &Recording, scene: &Scene, path: &Path) -> Result<()> {
        sim::write_mcap(
            path,
            &self.robot,
            crate::robot::PR2_ARM_URDF,
            scene,
            rec,
            None,
        )
    }

    /// Explain an executed log like any demo, as a run tagged `execute` and `method:M`.
    fn explain(&self, path: &Path, outcome: &ex::Outcome, seed: Option<u64>) -> Result<RunRecord> {
        let opts = PriorSpec::load_options_for(
            std::slice::from_ref(&self.inputs.prior),
            LoadOptions::default(),
        );
        Job::load(path, &opts, self.inputs.clone())?
            .with_tags(vec!["execute".into(), format!("method:{}", outcome.method)])
            .with_execution(ExecutionOutcome {
                method: outcome.method.clone(),
                source_run: self.record.id.clone(),
                scene_seed: seed,
                intended: outcome.intended.clone(),
                visited: outcome.visited.clone(),
                success: outcome.success,
                reach_errors_m: outcome.reach_errors_m.clone(),
            })
            .explain(|_| {})
    }

    /// Run the program once with one grounding (`method`, or the folder's default) and
    /// explain the execution; the log goes to `out` (with its camera frames), else to a
    /// scratch file. `keep` is given the explanation's record (to store it).
    pub fn execute(
        &self,
        method: Option<Method>,
        choice: SceneChoice,
        out: Option<&Path>,
        keep: impl FnOnce(&RunRecord) -> Result<()>,
    ) -> Result<Execution> {
        let grounding = &self.groundings
            [grounding::pick_grounding(&self.groundings, method, &self.grounding_dir)?];
        let scene = self.scene(choice);
        let seed = match choice {
            SceneChoice::Original => None,
            SceneChoice::New(_, s) => Some(s),
        };
        let t0 = std::time::Instant::now();
        let (mut rec, outcome) = ex::run_grounded(
            &self.robot,
            &scene,
            &self.trace,
            &self.gains,
            grounding,
            &self.objects,
        )?;
        let execute_s = t0.elapsed().as_secs_f64();
        // Rendering and compressing the camera frames is most of the writing; the
        // explanation does not read them, so only a log the user keeps has them.
        if out.is_none() {
            rec.frames.clear();
        }
        let path = out.map_or_else(|| self.scratch.join("execution.mcap"), Path::to_path_buf);
        self.write(&rec, &scene, &path)?;
        let explained = self.explain(&path, &outcome, seed)?;
        keep(&explained)?;
        let same_program =
            ex::same_program(&self.trace, &crate::program::expand(&explained.program));
        let fidelity = seed.is_none().then(|| {
            let step = 10;
            // The program's part: the look move before it is the executor's own.
            let program_from = outcome.look.as_ref().map_or(0, |l| l.samples);
            let a: Vec<Vec<f64>> = rec.positions[program_from..]
                .iter()
                .step_by(step)
                .cloned()
                .collect();
            let demo = &self.demo.demo;
            let b: Vec<Vec<f64>> = (0..demo.len())
                .step_by(step)
                .map(|t| demo.position(t).to_vec())
                .collect();
            let (dtw_mean_rad, joint_rmse_rad) = ex::dtw(&a, &b);
            Fidelity {
                dtw_mean_rad,
                joint_rmse_rad,
                demo_program: self.record.program_text.clone(),
                executed_program: explained.program_text.clone(),
            }
        });
        Ok(Execution {
            method: grounding.method().name(),
            scene_seed: seed,
            outcome,
            execute_s,
            execute_and_explain_s: t0.elapsed().as_secs_f64(),
            log: path,
            session: explained.id.clone(),
            same_program,
            k_demo: self.objects.len(),
            k_executed: explained.summary.k,
            program_instructions: self.trace.len(),
            fidelity,
            explained,
        })
    }

    /// Every grounding, and the end-to-end network `model` alone when the plan says so, on
    /// the plan's scenes; each execution is explained and given to `keep`.
    /// `progress(done, scenes, line)` says how each scene went.
    pub fn scene_study(
        &self,
        plan: &StudyPlan,
        model: Option<&crate::attribution::Model>,
        mut keep: impl FnMut(RunRecord) -> Result<()>,
        mut progress: impl FnMut(usize, usize, &str),
    ) -> Result<SceneStudy> {
        let scenes = plan.scenes;
        let names: Vec<String> = self
            .groundings
            .iter()
            .map(|g| g.method().name().to_string())
            .chain(model.map(|_| "end-to-end".to_string()))
            .collect();
        let mut tally: Vec<ex::Tally> = names.iter().map(|m| ex::Tally::new(m)).collect();
        let t0 = std::time::Instant::now();
        let intended: Vec<usize> = self.trace.iter().map(|&s| self.objects[s]).collect();
        let duration = self.demo.demo.times.last().copied().unwrap_or(40.0);
        for i in 1..=scenes {
            let seed = plan.first_seed + i as u64 - 1;
            let scene = ex::scene_under(&self.robot, plan.condition, seed);
            let mut line = Vec::new();
            let mut runs: Vec<Result<(Recording, ex::Outcome)>> = Vec::new();
            for g in &self.groundings {
                let run = ex::run_grounded(
                    &self.robot,
                    &scene,
                    &self.trace,
                    &self.gains,
                    g,
                    &self.objects,
                );
                if let Err(e) = &run {
                    line.push(format!("{}: {e:#}", g.method().name()));
                }
                runs.push(run);
            }
            if let Some(model) = model {
                runs.push(Ok(ex::run_end_to_end(
                    &self.robot,
                    &scene,
                    model,
                    &intended,
                    duration,
                )?));
            }
            for (k, run) in runs.iter_mut().enumerate() {
                let (rec, out) = match run {
                    Ok(r) => r,
                    Err(why) => {
                        tally[k].add_unread(intended.len(), seed, why);
                        continue;
                    }
                };
                let path = self
                    .scratch
                    .join(format!("scene{seed}-{}.mcap", out.method));
                rec.frames.clear();
                self.write(rec, &scene, &path)?;
                let mut r = self.explain(&path, out, Some(seed))?;
                r.spec.log = format!(
                    "execute:{}:{}-scene{seed}:{}",
                    self.record.id,
                    plan.condition.name(),
                    out.method
                );
                keep(r)?;
                let _ = std::fs::remove_file(&path);
                tally[k].add(out);
                line.push(format!(
                    "{} {} ({}/{} moves{})",
                    out.method,
                    if out.success { "ok" } else { "FAILED" },
                    out.moves_right(),
                    out.intended.len(),
                    if out.look.is_some() {
                        ", read from the look pose"
                    } else {
                        ""
                    }
                ));
            }
            progress(i, scenes, &line.join(", "));
        }
        Ok(SceneStudy {
            condition: plan.condition,
            first_seed: plan.first_seed,
            scenes,
            methods: tally,
            seconds_per_scene: t0.elapsed().as_secs_f64() / scenes.max(1) as f64,
        })
    }
}

fn cm((median, worst): (f64, f64)) -> String {
    if median.is_finite() {
        format!("{:.2} / {:.2}", 100.0 * median, 100.0 * worst)
    } else {
        "-".into()
    }
}

impl SceneStudy {
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let share =
            |a: usize, n: usize| format!("{a}/{n} ({:.0}%)", 100.0 * a as f64 / n.max(1) as f64);
        let _ = writeln!(
            s,
            "over {} {} scenes, seeds {}..={} ({:.1} s per scene for all methods):",
            self.scenes,
            self.condition.name(),
            self.first_seed,
            self.first_seed + self.scenes.max(1) as u64 - 1,
            self.seconds_per_scene
        );
        let _ = writeln!(
            s,
            "{:<11} {:>13} {:>16} {:>22} {:>22}",
            "method", "scenes ok", "moves right", "goal error cm med/max", "reach error cm med/max"
        );
        for t in &self.methods {
            let _ = writeln!(
                s,
                "{:<11} {:>13} {:>16} {:>22} {:>22}",
                t.method,
                share(t.scenes_ok, t.scenes),
                share(t.moves_right, t.moves),
                cm(ex::Tally::median_worst(&t.goal_errors_m)),
                cm(ex::Tally::median_worst(&t.reach_errors_m))
            );
        }
        for t in &self.methods {
            if t.scenes_looked > 0 || t.scenes_unread > 0 {
                let _ = writeln!(
                    s,
                    "{}: {} scene(s) read from the look pose (at home the arm hid part of the table or came near the line of sight to an object); \
                     {} unread, {} of them because two objects looked like one symbol's",
                    t.method, t.scenes_looked, t.scenes_unread, t.scenes_ambiguous
                );
            }
            for (seed, why) in t.unread.iter().take(5) {
                let _ = writeln!(s, "  scene {seed}: {why}");
            }
            if t.unread.len() > 5 {
                let _ = writeln!(
                    s,
                    "  ... and {} more (--json lists them all)",
                    t.unread.len() - 5
                );
            }
        }
        let _ = writeln!(
            s,
            "goal error: from a move's grounded goal to its object's true goal (tool frame); reach error: from where the move ended \
             (within the switching radius of its goal, as the demonstrator's moves end) to that goal; a move is right when the arm \
             ends within {} cm of its object's goal and nearer it than any other",
            100.0 * ex::VISIT_RADIUS_M
        );
        s
    }
}

impl Execution {
    pub fn to_text(&self, run: &str) -> String {
        let show = |v: &[usize]| {
            let items: Vec<String> = v
                .iter()
                .map(|&o| {
                    if o == usize::MAX {
                        "-".into()
                    } else {
                        o.to_string()
                    }
                })
                .collect();
            items.join(",")
        };
        let o = &self.outcome;
        let scene = self.scene_seed.map_or("the demo's scene".to_string(), |s| {
            format!("rearranged scene {s}")
        });
        let mut s = format!(
            "executed run {run}'s program ({} instructions, {} grounding) on {scene}: {}/{} moves reached the intended object \
             (goal error median / worst {} cm; reach error {} cm): {}; {} samples in {:.2} s, {:.2} s with the explanation\n  \
             visited  {}\n  intended {}\n",
            self.program_instructions,
            self.method,
            o.moves_right(),
            self.program_instructions,
            cm(ex::Tally::median_worst(&o.goal_errors_m)),
            cm(ex::Tally::median_worst(&o.reach_errors_m)),
            if o.success { "success" } else { "FAILED" },
            o.samples,
            self.execute_s,
            self.execute_and_explain_s,
            show(&o.visited),
            show(&o.intended)
        );
        s += &format!(
            "explaining the execution: K = {} (demo {}), {}\n",
            self.k_executed,
            self.k_demo,
            if self.same_program {
                "the same program (trace equal up to relabelling)".to_string()
            } else {
                format!("a different program: {}", self.explained.program_text)
            }
        );
        if let Some(f) = &self.fidelity {
            s += &format!(
                "fidelity to the demonstration: DTW {:.4} rad mean, joint RMSE {:.4} rad along the DTW path\n",
                f.dtw_mean_rad, f.joint_rmse_rad
            );
        }
        s
    }
}
