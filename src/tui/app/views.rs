//! The workbench's views over more than one run: the two arms' pane (`A`) and the
//! dataset view (`D`), each filled by the engine on a thread of its own.

use super::super::keymap::{self, Action};
use super::super::state::{self, Mode};
use super::super::worker::{self, Command};
use super::App;
use crate::pipeline::{Job, LoadedLog};
use anyhow::{anyhow, Result};
use ratatui::crossterm::event::KeyCode;
use std::path::PathBuf;

impl App {
    /// The two arms' pane: each arm explained on its own by the engine the first time.
    pub(super) fn toggle_arms(&mut self) {
        if crate::pipeline::arms::parts(&self.demo).is_none() {
            self.state.message =
                Some("one arm: the two arms' pane is for a robot whose two arms both move".into());
            return;
        }
        self.state.arms_shown = !self.state.arms_shown;
        if self.state.arms_shown && self.state.arms.is_none() {
            self.state.message = Some("explaining each arm on its own...".into());
            let job = Job::new(self.log.clone(), self.state.a.inputs.clone());
            worker::explain_arms(job, self.tx.clone());
        }
    }

    /// Where the log came from, so the dataset view can read its other episodes.
    pub fn with_source(mut self, path: PathBuf, options: crate::log::LoadOptions) -> Self {
        self.source = Some((path, options));
        self
    }

    /// The dataset view: every episode read together by the engine the first time.
    pub(super) fn open_dataset(&mut self) {
        let Some((root, options)) = self
            .source
            .clone()
            .filter(|(p, _)| crate::log::is_dataset(p))
        else {
            self.state.message = Some(
                "the dataset view is for a LeRobot dataset (this log is one recording)".into(),
            );
            return;
        };
        self.state.mode = Mode::Dataset;
        if self.state.dataset.rows.is_empty() && !self.state.dataset.loading {
            self.state.dataset.loading = true;
            let spec = crate::session::dataset::DatasetSpec {
                root,
                episodes: None,
                shard: Default::default(),
                inputs: self.state.a.inputs.clone(),
                load: crate::log::LoadOptions {
                    episode: None,
                    ..options
                },
                tags: vec!["workbench".into()],
            };
            worker::read_dataset(spec, self.state.store.clone(), self.tx.clone());
        }
    }

    pub(super) fn dataset_key(&mut self, code: KeyCode, action: Option<Action>) -> bool {
        use keymap::CompareAction as C;
        let view = &mut self.state.dataset;
        let n = view.rows.len();
        let chosen = view
            .rows
            .get(view.selected.min(n.saturating_sub(1)))
            .map(|r| r.episode);
        match code {
            KeyCode::Enter | KeyCode::Char('b') => {
                if let Some(e) = chosen {
                    if let Err(err) = self.open_episode(e, code != KeyCode::Enter) {
                        self.state.message = Some(format!("{err:#}"));
                    }
                }
                return true;
            }
            KeyCode::Char('D') => {
                self.state.mode = Mode::Main;
                return true;
            }
            _ => {}
        }
        match keymap::compare_action_of(code) {
            Some(C::Close) => self.state.mode = Mode::Main,
            Some(C::Down(k)) => view.selected = (view.selected + k).min(n.saturating_sub(1)),
            Some(C::Up(k)) => view.selected = view.selected.saturating_sub(k),
            Some(_) => {}
            None if action == Some(Action::Help) => self.state.mode = Mode::Help,
            None => return false,
        }
        true
    }

    /// Read episode `e` of the dataset and explain it: in place of the run on screen, or
    /// (`beside`) as the B side, A/B with the episode on screen.
    fn open_episode(&mut self, e: usize, beside: bool) -> Result<()> {
        let (root, options) = self.source.clone().ok_or_else(|| anyhow!("no dataset"))?;
        let log = LoadedLog::read(
            &root,
            &crate::log::LoadOptions {
                episode: Some(e),
                ..options
            },
        )?;
        self.state.mode = Mode::Main;
        if beside {
            self.b_log = Some(log);
            self.state.b = Some(state::Side::new(self.state.a.inputs.clone()));
            self.restart(1);
            let t = self.state.t();
            if let Some(w) = &self.workers[1] {
                w.send(Command::Seek(t));
            }
            self.state.message = Some(format!("B: episode {e}, beside A (b closes it)"));
        } else {
            self.demo = log.demo.clone();
            self.log = log;
            self.state.log_name = format!("episode {e}");
            self.state.arms = None;
            self.state.arms_shown = false;
            self.state.baseline = None;
            self.restart(0);
            if self.state.b.is_some() {
                self.restart(1);
            }
            self.state.message = Some(format!("episode {e}"));
        }
        Ok(())
    }
}
