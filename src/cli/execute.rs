use super::*;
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
    use crate::pipeline::synthesis::{Executor, SceneChoice};
    let store = a.store.store();
    let (record, log) = store.run_and_log(&a.run, &a.load.options()?)?;
    let run = record.id.clone();
    let executor = Executor::new(record, log, &a.grounding)?;
    if let Some(n) = a.scenes {
        let path = a
            .model
            .clone()
            .unwrap_or_else(crate::attribution::bundled_model_path);
        let model = crate::attribution::Model::load(&path)
            .with_context(|| format!("loading the end-to-end network {}", path.display()))?;
        let bar = Progress::bar("scenes", n as u64);
        let study = executor.scene_study(
            n,
            &model,
            |r| store.save(&r).map(|_| ()),
            |i, n, line| bar.note(i as u64, &format!("[{i}/{n}] scene {i}: {line}")),
        )?;
        bar.finish();
        return emit(&study, a.json, |s| {
            s.to_text() + "stored as sessions: funnel compare --tag execute --by method\n"
        });
    }
    let scene = match a.scene.as_str() {
        "original" => SceneChoice::Original,
        s => SceneChoice::Rearranged(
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
