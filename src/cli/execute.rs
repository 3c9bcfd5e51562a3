use super::args::{GroundingMethod, LoadArgs, StoreArgs};
use super::print::emit;
use super::progress::Progress;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub(crate) struct ExecuteArgs {
    /// Run id (or a unique part of it, or `last`) whose program is executed.
    pub(crate) run: String,
    /// Grounding networks from `funnel ground`.
    #[arg(long)]
    pub(crate) grounding: PathBuf,
    /// Which grounding in --grounding runs on one scene: keypoint (the default when the
    /// folder has it) or paper. With --scenes, every grounding in the folder runs.
    #[arg(long, value_enum)]
    pub(crate) method: Option<GroundingMethod>,
    /// The scene: `original` (the demo's), or a seed for a new one under --condition.
    #[arg(long, default_value = "original")]
    pub(crate) scene: String,
    /// Instead of one scene: this many new scenes under --condition (seeds from
    /// --first-seed on), every grounding in --grounding and the end-to-end network alone,
    /// each execution explained and stored as a session (tags execute, method:M).
    #[arg(long)]
    pub(crate) scenes: Option<usize>,
    /// How new scenes differ from the demo's: rearranged (objects placed anew),
    /// distractor (rearranged, with a copy of one object as well), brightness (rearranged,
    /// light 30% brighter on even seeds, darker on odd), swapped (the demo's arrangement
    /// with two objects exchanged).
    #[arg(long, value_enum, default_value = "rearranged")]
    pub(crate) condition: Condition,
    /// The first scene seed of --scenes.
    #[arg(long, default_value_t = 1)]
    pub(crate) first_seed: u64,
    /// With --scenes: run the groundings only, not the end-to-end network beside them.
    #[arg(long)]
    pub(crate) no_end_to_end: bool,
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

/// A scene condition, as `--condition` names it.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Condition {
    Rearranged,
    Distractor,
    Brightness,
    Swapped,
}

impl From<Condition> for crate::grounding::executor::SceneCondition {
    fn from(c: Condition) -> Self {
        use crate::grounding::executor::SceneCondition as S;
        match c {
            Condition::Rearranged => S::Rearranged,
            Condition::Distractor => S::Distractor,
            Condition::Brightness => S::Brightness,
            Condition::Swapped => S::Swapped,
        }
    }
}

pub(crate) fn execute(a: ExecuteArgs) -> Result<()> {
    use crate::pipeline::synthesis::{Executor, SceneChoice, StudyPlan};
    let store = a.store.store();
    let (record, log) = store.run_and_log(&a.run, &a.load.options()?)?;
    let run = record.id.clone();
    let executor = Executor::new(record, log, &a.grounding)?;
    if let Some(n) = a.scenes {
        let model =
            if a.no_end_to_end {
                None
            } else {
                let path = a
                    .model
                    .clone()
                    .unwrap_or_else(crate::attribution::bundled_model_path);
                Some(crate::attribution::Model::load(&path).with_context(|| {
                    format!("loading the end-to-end network {}", path.display())
                })?)
            };
        let plan = StudyPlan {
            condition: a.condition.into(),
            scenes: n,
            first_seed: a.first_seed,
        };
        let bar = Progress::bar("scenes", n as u64);
        let study = executor.scene_study(
            &plan,
            model.as_ref(),
            |r| store.save(&r).map(|_| ()),
            |i, n, line| {
                let seed = plan.first_seed + i as u64 - 1;
                bar.note(i as u64, &format!("[{i}/{n}] scene {seed}: {line}"))
            },
        )?;
        bar.finish();
        return emit(&study, a.json, |s| {
            s.to_text() + "stored as sessions: funnel compare --tag execute --by method\n"
        });
    }
    let scene = match a.scene.as_str() {
        "original" => SceneChoice::Original,
        s => SceneChoice::New(
            a.condition.into(),
            s.parse()
                .map_err(|_| anyhow::anyhow!("--scene: '{s}' is neither `original` nor a seed"))?,
        ),
    };
    let mut saved = PathBuf::new();
    let done = executor.execute(a.method.map(Into::into), scene, a.out.as_deref(), |r| {
        saved = store.save(r)?;
        Ok(())
    })?;
    emit(&done, a.json, |d| {
        let mut text = d.to_text(&run);
        if a.out.is_some() {
            text += &format!(
                "wrote {}; explained as session {} ({})\n",
                d.log.display(),
                d.session,
                saved.display()
            );
        }
        text
    })
}
