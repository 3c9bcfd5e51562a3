//! `funnel ground` end to end: train the chosen groundings of a run's symbols, then
//! measure how far each puts its goals from the objects' true goals in rearranged scenes
//! (pixels in the image), as a table, a JSON report and an SVG box plot.

use super::{
    executor as ex, keypoint, BoxStats, Grounding, Method, NetTraining, Recipe, RunSymbols,
};
use crate::log::Demo;
use crate::robot::RobotModel;
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// How to train: images per symbol, epochs (default: each method's own), seed.
#[derive(Debug, Clone)]
pub struct TrainingPlan {
    pub methods: Vec<Method>,
    pub per_symbol: usize,
    pub epochs: Option<usize>,
    pub seed: u64,
}

impl TrainingPlan {
    /// Train every method of the plan on the demo's images and save each in `out`.
    pub fn train(
        &self,
        demo: &Demo,
        run: &RunSymbols,
        out: &Path,
        log: impl FnMut(&str),
    ) -> Result<Vec<Grounding>> {
        if self.per_symbol < 2 {
            bail!(
                "grounding needs at least 2 training images per symbol, got {}",
                self.per_symbol
            );
        }
        if self.epochs == Some(0) {
            bail!("grounding needs at least 1 training epoch");
        }
        super::check_supported(demo)?;
        let recipe = Recipe {
            per_symbol: self.per_symbol,
            seed: self.seed,
            ..Default::default()
        };
        let mut training = BTreeMap::new();
        for (m, base) in [
            (Method::Keypoint, keypoint::training_defaults()),
            (Method::Paper, super::training_defaults()),
        ] {
            let epochs = self.epochs.unwrap_or(base.epochs);
            training.insert(
                m.name(),
                NetTraining {
                    epochs,
                    seed: self.seed,
                    ..base
                },
            );
        }
        super::ground_methods(demo, run, &self.methods, &recipe, &training, out, log)
    }
}

/// One method's projection errors, per symbol and over all.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MethodErrors {
    pub method: &'static str,
    pub train_s: f64,
    pub per_symbol: Vec<BoxStats>,
    /// Scenes in which the symbol's object was not found.
    pub not_found: Vec<usize>,
    pub all: BoxStats,
}

/// The projection-error study, as `projection-error.json` keeps it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProjectionReport {
    pub run: String,
    pub images_per_symbol: usize,
    pub test_scenes: usize,
    /// The scene object each symbol's goal belongs to.
    pub objects: Vec<usize>,
    pub methods: Vec<MethodErrors>,
}

/// Measure `groundings` on `scenes` rearranged scenes and write the report and box plot
/// into `out` (`projection-error.json`, `projection-error.svg`).
pub fn measure_projection(
    demo: &Demo,
    run: &RunSymbols,
    groundings: &[Grounding],
    images_per_symbol: usize,
    scenes: usize,
    out: &Path,
    progress: impl FnMut(usize, usize),
) -> Result<ProjectionReport> {
    let robot = RobotModel::bundled_pr2_arm();
    let objects = ex::symbol_objects(&ex::demo_scene(demo)?, &run.goals);
    let errors = ex::projection_study(&robot, groundings, &objects, scenes, progress)?;
    let (mut labels, mut boxes, mut fills) = (Vec::new(), Vec::new(), Vec::new());
    let symbols = groundings.iter().map(|g| g.symbols()).max().unwrap_or(0);
    for s in 0..symbols {
        for (g, e) in groundings.iter().zip(&errors) {
            if let Some(e) = e.get(s) {
                labels.push(if groundings.len() > 1 {
                    format!("s{s} {}", g.method().name())
                } else {
                    format!("symbol {s}")
                });
                boxes.push(BoxStats::of(e));
                fills.push(if g.method() == Method::Keypoint {
                    "#9cf"
                } else {
                    "#fc9"
                });
            }
        }
    }
    let title = format!("goal projection error on {scenes} rearranged scenes");
    let svg = super::box_plot_svg_filled(&title, &labels, &boxes, &fills, "pixels (160x120 image)");
    let svg_path = out.join("projection-error.svg");
    std::fs::write(&svg_path, svg)
        .with_context(|| format!("cannot write {}", svg_path.display()))?;
    let methods = groundings
        .iter()
        .zip(&errors)
        .map(|(g, e)| MethodErrors {
            method: g.method().name(),
            train_s: g.training_seconds(),
            per_symbol: e.iter().map(|e| BoxStats::of(e)).collect(),
            not_found: e
                .iter()
                .map(|e| e.iter().filter(|x| !x.is_finite()).count())
                .collect(),
            all: BoxStats::of(&e.concat()),
        })
        .collect();
    let report = ProjectionReport {
        run: run.run_id.clone(),
        images_per_symbol,
        test_scenes: scenes,
        objects,
        methods,
    };
    let json_path = out.join("projection-error.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    Ok(report)
}

impl ProjectionReport {
    pub fn to_text(&self, out: &Path) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "goal projection error (pixels) on {} rearranged scenes, {}:",
            self.test_scenes,
            out.display()
        );
        let _ = writeln!(
            s,
            "{:<9} {:<8} {:>7} {:>6} {:>7} {:>6} {:>7} {:>11} {:>7} {:>9}",
            "method", "symbol", "object", "n", "median", "q1", "q3", "whiskers", "max", "not found"
        );
        for m in &self.methods {
            for (k, st) in m.per_symbol.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "{:<9} {:<8} {:>7} {:>6} {:>7.2} {:>6.2} {:>7.2} {:>11} {:>7.1} {:>9}",
                    m.method,
                    k,
                    self.objects[k],
                    st.n,
                    st.median,
                    st.q1,
                    st.q3,
                    format!("{:.1}-{:.1}", st.whisker_lo, st.whisker_hi),
                    st.max,
                    m.not_found[k]
                );
            }
            let a = &m.all;
            let _ = writeln!(
                s,
                "{:<9} {:<8} {:>7} {:>6} {:>7.2} {:>6.2} {:>7.2}   (trained in {:.1} s)",
                m.method, "all", "-", a.n, a.median, a.q1, a.q3, m.train_s
            );
        }
        let _ = writeln!(
            s,
            "box plot: {}",
            out.join("projection-error.svg").display()
        );
        s
    }
}
