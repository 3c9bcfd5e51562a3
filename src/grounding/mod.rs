//! Symbol grounding and synthesis (paper, Symbol grounding; From explanation to
//! synthesis): a perception network per controller symbol reads that controller's goal
//! off an image, so the induced program can run in scenes it has never seen.
//!
//! Training images, by the paper's augmentation: for each symbol, a patch is cropped
//! around the projection of its goal (tool frame at the goal, through forward
//! kinematics and the camera) in the demo frame where the arm is farthest from it. New
//! images start from demo frames with every symbol's patch region filled with the median
//! colour of that region's border (a crude inpainting), then the symbol's patch is
//! pasted at the projection of a joint state sampled from the workspace, and the other
//! symbols' patches elsewhere as distractors. Workspace states are inverse-kinematics
//! solutions for tool positions drawn uniformly over the goals' bounding box (widened by
//! `margin`) at the goals' mean height; the patch goes where the solution projects, so
//! every label is known exactly (for points the arm cannot reach, the label is the IK's
//! nearest answer, off the goal plane).
//!
//! Limits: a patch is cut from one frame, so lighting, scale and perspective do not
//! change with position (fine for a fixed overhead camera and a flat table, not for
//! objects that move in depth); the inpainting leaves a flat-coloured square where the
//! object was; goals are assumed to lie on one height above the table.

use data::project;
mod data;
pub mod executor;
pub mod keypoint;
pub mod net;
pub mod study;
pub mod view;

use crate::attribution::image_input;
use crate::log::{Demo, Frame};
use crate::robot::RobotModel;
use anyhow::{bail, Context, Result};
pub(crate) use data::{border_median, patch_box};
pub use data::{cutouts, training_images, Cutouts, Example, Recipe, RunSymbols, Workspace};
use std::path::Path;

pub use keypoint::KeypointNet;
pub use net::{training_defaults, GroundingNet, NetTraining};

/// Grounding and execution are built for reaching scenes (objects to move above); a run
/// whose log models a gripper beside the arm (the tower task) is refused by name.
pub fn check_supported(demo: &Demo) -> Result<()> {
    if demo.dof() > demo.arm_dof() {
        bail!(
            "{} models {} beside the arm: grounding and execution cover the inspection task's reaching scenes, not gripper tasks such as the tower task",
            demo.source.display(),
            demo.joint_names[demo.arm_dof()..].join(", ")
        );
    }
    Ok(())
}

/// Train every symbol's network and save them in `dir`; `progress` gets a line per epoch.
pub fn ground(
    demo: &Demo,
    run: &RunSymbols,
    recipe: &Recipe,
    training: &NetTraining,
    dir: &Path,
    mut progress: impl FnMut(&str),
) -> Result<Vec<GroundingNet>> {
    let data = training_images(demo, run, recipe, |d, t| {
        progress(&format!("training images: {d}/{t}"))
    })?;
    let mut nets = Vec::new();
    for (s, examples) in data.iter().enumerate() {
        let net = net::train(
            examples,
            s,
            run.joints.clone(),
            &run.run_id,
            training,
            |e, n, loss| progress(&format!("symbol {s}: epoch {e}/{n}: loss {loss:.4}")),
        )?;
        net.save(dir)?;
        nets.push(net);
    }
    std::fs::write(
        dir.join("grounding.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "run_id": run.run_id, "log": run.log, "symbols": nets.len(), "per_symbol": recipe.per_symbol, "patch": recipe.patch, "margin": recipe.margin, "seed": recipe.seed
        }))?,
    )?;
    Ok(nets)
}

/// How symbols are grounded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Funnel's default: a keypoint network finds the object, geometry gives the goal.
    Keypoint,
    /// The paper's: a network per symbol regresses the joint-angle goal from 64x64.
    Paper,
}

impl Method {
    pub const ALL: [Method; 2] = [Method::Keypoint, Method::Paper];
    pub fn name(self) -> &'static str {
        match self {
            Method::Keypoint => "keypoint",
            Method::Paper => "paper",
        }
    }
    pub fn parse(s: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// A symbol's goal as one grounding reads it off an image.
#[derive(Debug, Clone)]
pub struct GoalReading {
    pub goal: Vec<f64>,
    /// Where the object was seen (keypoint grounding), continuous pixels.
    pub object_pixel: Option<(f64, f64)>,
    /// How much of the object showed, as a share of its pixels in the demo (keypoint
    /// grounding; the paper's regression cannot tell).
    pub share: Option<f64>,
    /// Two objects looked like this symbol's.
    pub ambiguous: bool,
    /// Why the symbol counts as not found in the image, if it does.
    pub not_found: Option<String>,
}

/// The trained grounding of a run's symbols, by either method.
pub enum Grounding {
    Keypoint(Box<KeypointNet>),
    Paper(Vec<GroundingNet>),
}

impl Grounding {
    pub fn method(&self) -> Method {
        match self {
            Grounding::Keypoint(_) => Method::Keypoint,
            Grounding::Paper(_) => Method::Paper,
        }
    }

    pub fn symbols(&self) -> usize {
        match self {
            Grounding::Keypoint(k) => k.meta.symbols,
            Grounding::Paper(n) => n.len(),
        }
    }

    /// Seconds its training took.
    pub fn training_seconds(&self) -> f64 {
        match self {
            Grounding::Keypoint(k) => k.meta.training.seconds,
            Grounding::Paper(n) => n.iter().map(|n| n.meta.training.seconds).sum(),
        }
    }

    /// Every symbol's goal read off one rgb8 image, found or not.
    pub fn readings(
        &self,
        robot: &RobotModel,
        cam: &crate::robot::CameraModel,
        rgb: &[u8],
    ) -> Result<Vec<GoalReading>> {
        match self {
            Grounding::Keypoint(net) => {
                let found = net.detect(rgb, cam.width, cam.height)?;
                Ok(found
                    .iter()
                    .zip(&net.meta.geometry)
                    .enumerate()
                    .map(|(s, (d, g))| {
                        // Solving IK for a symbol not found would be wasted work.
                        let usable = d.found() && d.rival.is_none();
                        let goal = usable.then(|| g.goal_at(robot, cam, d.u, d.v)).flatten();
                        let not_found = if !d.found() {
                            Some(format!(
                                "symbol {s}: its object is not in the image (largest blob {} pixels, {:.0}% of its size in the demo; at least {:.0}% needed)",
                                d.pixels,
                                100.0 * d.share,
                                100.0 * keypoint::NOT_FOUND_SHARE
                            ))
                        } else if let Some((u, v, n)) = d.rival {
                            Some(format!(
                                "symbol {s}: {} (at pixels ({:.0}, {:.0}), {} pixels, and ({u:.0}, {v:.0}), {n} pixels), so it cannot tell which one the program means",
                                executor::AMBIGUOUS, d.u, d.v, d.pixels
                            ))
                        } else if goal.is_none() {
                            Some(format!("symbol {s}: the camera ray through pixel ({:.1}, {:.1}) does not meet the object's height", d.u, d.v))
                        } else {
                            None
                        };
                        GoalReading {
                            goal: goal.unwrap_or_else(|| g.goal.clone()),
                            object_pixel: Some((d.u, d.v)),
                            share: Some(g.visible_share(cam, d)),
                            ambiguous: d.rival.is_some(),
                            not_found,
                        }
                    })
                    .collect())
            }
            Grounding::Paper(nets) => {
                let img = input_of(rgb.to_vec(), cam.width, cam.height);
                nets.iter()
                    .map(|n| {
                        Ok(GoalReading {
                            goal: n.predict(&img)?,
                            object_pixel: None,
                            share: None,
                            ambiguous: false,
                            not_found: None,
                        })
                    })
                    .collect()
            }
        }
    }

    /// Every symbol's goal read off one image; a symbol not found is an error naming it.
    pub fn read_goals(
        &self,
        robot: &RobotModel,
        cam: &crate::robot::CameraModel,
        rgb: &[u8],
    ) -> Result<Vec<Vec<f64>>> {
        let r = self.readings(robot, cam, rgb)?;
        let missing: Vec<&str> = r.iter().filter_map(|g| g.not_found.as_deref()).collect();
        if !missing.is_empty() {
            bail!(
                "{} grounding cannot read every goal: {}",
                self.method().name(),
                missing.join("; ")
            );
        }
        Ok(r.into_iter().map(|g| g.goal).collect())
    }

    fn dir_of(dir: &Path, method: Method) -> std::path::PathBuf {
        dir.join(method.name())
    }
}

/// Train the chosen methods' networks for a run and save them in `dir` (a folder per
/// method, and `grounding.json` naming them); `progress` gets a line per epoch.
pub fn ground_methods(
    demo: &Demo,
    run: &RunSymbols,
    methods: &[Method],
    recipe: &Recipe,
    training: &std::collections::BTreeMap<&'static str, NetTraining>,
    dir: &Path,
    mut progress: impl FnMut(&str),
) -> Result<Vec<Grounding>> {
    check_supported(demo)?;
    let mut out = Vec::new();
    for &m in methods {
        let cfg = training.get(m.name()).cloned().unwrap_or_else(|| match m {
            Method::Keypoint => keypoint::training_defaults(),
            Method::Paper => training_defaults(),
        });
        let sub = Grounding::dir_of(dir, m);
        let g = match m {
            Method::Keypoint => {
                let net = keypoint::ground(demo, run, recipe, &cfg, &mut progress)?;
                net.save(&sub)?;
                Grounding::Keypoint(Box::new(net))
            }
            Method::Paper => {
                Grounding::Paper(ground(demo, run, recipe, &cfg, &sub, &mut progress)?)
            }
        };
        out.push(g);
    }
    let names: Vec<&str> = out.iter().map(|g| g.method().name()).collect();
    std::fs::write(
        dir.join("grounding.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "run_id": run.run_id, "log": run.log, "methods": names, "symbols": out.first().map_or(0, |g| g.symbols()),
            "per_symbol": recipe.per_symbol, "patch": recipe.patch, "margin": recipe.margin, "seed": recipe.seed
        }))?,
    )
    .with_context(|| format!("cannot write {}", dir.join("grounding.json").display()))?;
    Ok(out)
}

/// Every method's grounding in a folder written by [`ground_methods`] (a folder of the
/// paper's networks alone, as earlier versions wrote, loads as the paper's method).
pub fn load_groundings(dir: &Path) -> Result<Vec<Grounding>> {
    let path = dir.join("grounding.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| anyhow::anyhow!("{}: not a grounding folder ({e})", dir.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let Some(methods) = v.get("methods").and_then(|m| m.as_array()) else {
        return Ok(vec![Grounding::Paper(load_all(dir)?)]);
    };
    methods
        .iter()
        .map(|m| {
            let name = m.as_str().unwrap_or("");
            match Method::parse(name) {
                Some(Method::Keypoint) => Ok(Grounding::Keypoint(Box::new(KeypointNet::load(
                    &Grounding::dir_of(dir, Method::Keypoint),
                )?))),
                Some(Method::Paper) => Ok(Grounding::Paper(load_all(&Grounding::dir_of(
                    dir,
                    Method::Paper,
                ))?)),
                None => bail!(
                    "{}: unknown grounding method {m} (expected keypoint or paper)",
                    path.display()
                ),
            }
        })
        .collect()
}

/// One method's grounding from a folder; `None` picks the default (keypoint when present).
pub fn load_grounding(dir: &Path, method: Option<Method>) -> Result<Grounding> {
    let mut all = load_groundings(dir)?;
    let i = pick_grounding(&all, method, dir)?;
    Ok(all.swap_remove(i))
}

/// Which of a folder's groundings `method` names; `None` picks the default (keypoint when
/// present).
pub fn pick_grounding(all: &[Grounding], method: Option<Method>, dir: &Path) -> Result<usize> {
    let want = method.unwrap_or(if all.iter().any(|g| g.method() == Method::Keypoint) {
        Method::Keypoint
    } else {
        Method::Paper
    });
    all.iter().position(|g| g.method() == want).ok_or_else(|| {
        let have: Vec<&str> = all.iter().map(|g| g.method().name()).collect();
        anyhow::anyhow!(
            "{} holds no {} grounding (it holds: {})",
            dir.display(),
            want.name(),
            have.join(", ")
        )
    })
}

/// Every symbol's network from a folder written by [`ground`].
pub fn load_all(dir: &Path) -> Result<Vec<GroundingNet>> {
    let text = std::fs::read_to_string(dir.join("grounding.json"))
        .map_err(|e| anyhow::anyhow!("{}: not a grounding folder ({e})", dir.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)?;
    let n = v["symbols"]
        .as_u64()
        .ok_or_else(|| anyhow::anyhow!("{}/grounding.json: no 'symbols'", dir.display()))?
        as usize;
    (0..n).map(|s| GroundingNet::load(dir, s)).collect()
}

/// The 64x64 input of a rendered rgb8 image.
pub fn input_of(rgb: Vec<u8>, w: u32, h: u32) -> Vec<f32> {
    image_input(&Frame {
        stamp_ns: 0,
        time: 0.0,
        width: w,
        height: h,
        rgb,
    })
}

/// Projection of a goal into the image, pixels.
pub fn goal_pixel(
    robot: &RobotModel,
    cam: &crate::robot::CameraModel,
    q: &[f64],
) -> Option<(f64, f64)> {
    project(robot, cam, q)
}

/// Five-number summary for a box plot: whiskers at the furthest points within 1.5 IQR.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BoxStats {
    pub n: usize,
    pub median: f64,
    pub q1: f64,
    pub q3: f64,
    pub whisker_lo: f64,
    pub whisker_hi: f64,
    pub max: f64,
}

impl BoxStats {
    pub fn of(values: &[f64]) -> Self {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let q = |f: f64| crate::scoring::quantile(&v, f);
        let (q1, q3) = (q(0.25), q(0.75));
        let iqr = q3 - q1;
        let whisker_lo = v
            .iter()
            .copied()
            .find(|&x| x >= q1 - 1.5 * iqr)
            .unwrap_or(f64::NAN);
        let whisker_hi = v
            .iter()
            .rev()
            .copied()
            .find(|&x| x <= q3 + 1.5 * iqr)
            .unwrap_or(f64::NAN);
        BoxStats {
            n: v.len(),
            median: q(0.5),
            q1,
            q3,
            whisker_lo,
            whisker_hi,
            max: v.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// A box plot as SVG (written directly: plotting crates need a font file for any text,
/// and this needs none).
pub fn box_plot_svg(title: &str, labels: &[String], stats: &[BoxStats], unit: &str) -> String {
    box_plot_svg_filled(title, labels, stats, &vec!["#9cf"; stats.len()], unit)
}

/// [`box_plot_svg`] with a fill colour per box (a method's, say).
pub fn box_plot_svg_filled(
    title: &str,
    labels: &[String],
    stats: &[BoxStats],
    fills: &[&str],
    unit: &str,
) -> String {
    let (w, h, left, bottom, top) = (120.0 + 110.0 * stats.len() as f64, 360.0, 70.0, 50.0, 40.0);
    let ymax = stats
        .iter()
        .map(|s| s.whisker_hi.max(s.q3))
        .fold(1.0f64, f64::max)
        * 1.15;
    let y = |v: f64| top + (h - top - bottom) * (1.0 - v / ymax);
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    s += &format!(
        r#"<rect width="{w}" height="{h}" fill="white"/><text x="{}" y="22" text-anchor="middle" font-size="14">{title}</text>"#,
        w / 2.0
    );
    // Axis and ticks.
    s += &format!(
        r#"<line x1="{left}" y1="{top}" x2="{left}" y2="{}" stroke="black"/>"#,
        h - bottom
    );
    for i in 0..=5 {
        let v = ymax * i as f64 / 5.0;
        s += &format!(
            r##"<line x1="{}" y1="{yy}" x2="{}" y2="{yy}" stroke="#ddd"/><text x="{}" y="{}" text-anchor="end">{v:.1}</text>"##,
            left,
            w - 20.0,
            left - 6.0,
            y(v) + 4.0,
            yy = y(v)
        );
    }
    s += &format!(
        r#"<text x="18" y="{}" transform="rotate(-90 18 {})" text-anchor="middle">{unit}</text>"#,
        h / 2.0,
        h / 2.0
    );
    for (i, (st, label)) in stats.iter().zip(labels).enumerate() {
        let cx = left + 60.0 + 110.0 * i as f64;
        s += &format!(
            r#"<line x1="{cx}" y1="{}" x2="{cx}" y2="{}" stroke="black"/>"#,
            y(st.whisker_lo),
            y(st.q1)
        );
        s += &format!(
            r#"<line x1="{cx}" y1="{}" x2="{cx}" y2="{}" stroke="black"/>"#,
            y(st.q3),
            y(st.whisker_hi)
        );
        for v in [st.whisker_lo, st.whisker_hi] {
            s += &format!(
                r#"<line x1="{}" y1="{yy}" x2="{}" y2="{yy}" stroke="black"/>"#,
                cx - 12.0,
                cx + 12.0,
                yy = y(v)
            );
        }
        s += &format!(
            r##"<rect x="{}" y="{}" width="48" height="{}" fill="{}" stroke="black"/>"##,
            cx - 24.0,
            y(st.q3),
            (y(st.q1) - y(st.q3)).max(0.5),
            fills.get(i).copied().unwrap_or("#9cf")
        );
        s += &format!(
            r#"<line x1="{}" y1="{yy}" x2="{}" y2="{yy}" stroke="black" stroke-width="2"/>"#,
            cx - 24.0,
            cx + 24.0,
            yy = y(st.median)
        );
        s += &format!(
            r#"<text x="{cx}" y="{}" text-anchor="middle">{label}</text>"#,
            h - bottom + 18.0
        );
        s += &format!(
            r#"<text x="{cx}" y="{}" text-anchor="middle" fill="gray">n={}</text>"#,
            h - bottom + 34.0,
            st.n
        );
    }
    s + "</svg>\n"
}
