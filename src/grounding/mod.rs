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

pub mod executor;
pub mod keypoint;
pub mod net;
pub mod study;
pub mod view;

use crate::attribution::image_input;
use crate::log::{Demo, Frame};
use crate::mend::{LoadOption, Mend};
use crate::robot::RobotModel;
use anyhow::{bail, Context, Result};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::path::Path;

pub use keypoint::KeypointNet;
pub use net::{training_defaults, GroundingNet, NetTraining};

/// How training images are made.
#[derive(Debug, Clone)]
pub struct Recipe {
    /// Images per symbol.
    pub per_symbol: usize,
    /// Side of the cropped patch, pixels of the demo's camera.
    pub patch: usize,
    /// Metres added around the goals' bounding box when sampling workspace positions.
    pub margin: f64,
    pub seed: u64,
}

impl Default for Recipe {
    fn default() -> Self {
        // 640 x 5 symbols: the paper's 3,200 images.
        Recipe {
            per_symbol: 640,
            patch: 18,
            margin: 0.10,
            seed: 0,
        }
    }
}

/// What grounding needs of an explained run: which run and log, the joints, and each
/// symbol's goal (by symbol).
#[derive(Debug, Clone)]
pub struct RunSymbols {
    pub run_id: String,
    pub log: String,
    pub joints: Vec<String>,
    pub goals: Vec<Vec<f64>>,
}

fn project(robot: &RobotModel, cam: &crate::robot::CameraModel, q: &[f64]) -> Option<(f64, f64)> {
    let p = cam.project(&robot.chain.tool_position(q));
    match p {
        crate::robot::Projection::Visible { u, v }
        | crate::robot::Projection::OutOfFrame { u, v } => Some((u, v)),
        crate::robot::Projection::Behind => None,
    }
}

/// A rectangle of pixels: (x0, y0, side).
fn patch_box(u: f64, v: f64, side: usize, w: usize, h: usize) -> (usize, usize) {
    let x0 = (u.round() as i64 - side as i64 / 2).clamp(0, (w - side) as i64) as usize;
    let y0 = (v.round() as i64 - side as i64 / 2).clamp(0, (h - side) as i64) as usize;
    (x0, y0)
}

/// The median colour, per channel, of the border of the `side` square at (x0, y0) of an
/// rgb8 image `w` pixels wide.
fn border_median(rgb: &[u8], w: usize, x0: usize, y0: usize, side: usize) -> [u8; 3] {
    let mut border: [Vec<u8>; 3] = Default::default();
    for i in 0..side {
        for (x, y) in [
            (x0 + i, y0),
            (x0 + i, y0 + side - 1),
            (x0, y0 + i),
            (x0 + side - 1, y0 + i),
        ] {
            for c in 0..3 {
                border[c].push(rgb[(y * w + x) * 3 + c]);
            }
        }
    }
    border.map(|mut b| {
        b.sort_unstable();
        b[b.len() / 2]
    })
}

/// Where goals can be: the goals' tool positions' bounding box (plus a margin), at their
/// mean height.
pub struct Workspace {
    pub lo: [f64; 2],
    pub hi: [f64; 2],
    pub z: f64,
}

impl Workspace {
    pub fn of(robot: &RobotModel, goals: &[Vec<f64>], margin: f64) -> Self {
        let ps: Vec<Vector3<f64>> = goals.iter().map(|g| robot.chain.tool_position(g)).collect();
        let lo = [
            ps.iter().map(|p| p.x).fold(f64::INFINITY, f64::min) - margin,
            ps.iter().map(|p| p.y).fold(f64::INFINITY, f64::min) - margin,
        ];
        let hi = [
            ps.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max) + margin,
            ps.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max) + margin,
        ];
        let z = ps.iter().map(|p| p.z).sum::<f64>() / ps.len().max(1) as f64;
        Workspace { lo, hi, z }
    }
    /// A goal with the tool at (x, y), solved near `rest`.
    pub fn goal_at(&self, robot: &RobotModel, x: f64, y: f64, rest: &[f64]) -> Vec<f64> {
        crate::sim::position_ik(robot, &Vector3::new(x, y, self.z), rest)
    }
}

/// One training image (the network's 64x64 input) and its goal.
pub type Example = (Vec<f32>, Vec<f64>);

/// What both methods' augmentations start from: each symbol's object cut from the demo,
/// and demo frames with every object painted out.
pub struct Cutouts {
    pub width: usize,
    pub height: usize,
    /// Side of a patch, pixels.
    pub side: usize,
    pub goals: Vec<Vec<f64>>,
    /// Each symbol's object in the frame it was cut from: the centre of its blob (pixel
    /// indices, so +0.5 in the camera's continuous coordinates).
    pub centres: Vec<(f64, f64)>,
    /// From each goal's projection to its object's centre, pixels.
    pub offsets: Vec<(f64, f64)>,
    /// rgb8 patches, `side` x `side`, centred on `centres`.
    pub patches: Vec<Vec<u8>>,
    pub backgrounds: Vec<Vec<u8>>,
}

/// Cut each symbol's object out of the demo and paint every object out of its frames.
pub fn cutouts(demo: &Demo, run: &RunSymbols, recipe: &Recipe) -> Result<Cutouts> {
    if demo.robot.joint_space {
        return Err(Mend::load(&[LoadOption::Urdf], format!("{}: grounding places each goal in the images through forward kinematics, and the log has no robot description; give the robot's URDF (load option `urdf`)",
            demo.source.display())).into());
    }
    let cam = demo.camera.as_ref().ok_or_else(|| {
        anyhow::anyhow!(
            "{}: no camera calibration, so goals cannot be projected into images",
            demo.source.display()
        )
    })?;
    if demo.images.is_empty() {
        bail!(
            "{}: no camera images to crop goal patches from",
            demo.source.display()
        );
    }
    let goals = run.goals.clone();
    if goals.is_empty() {
        bail!("run {} found no controllers to ground", run.run_id);
    }
    let robot = &demo.robot;
    let frames: Vec<std::sync::Arc<Frame>> = (0..demo.images.len())
        .step_by((demo.images.len() / 64).max(1))
        .map(|i| demo.images.frame(i))
        .collect::<Result<_>>()?;
    let (w, h) = (frames[0].width as usize, frames[0].height as usize);
    let side = recipe.patch.min(w).min(h);
    let tool_uv = |f: &Frame| {
        project(
            robot,
            cam,
            demo.position(crate::attribution::nearest_sample(demo, f.time)),
        )
    };
    let goal_uv: Vec<(f64, f64)> = goals
        .iter()
        .map(|g| project(robot, cam, g).unwrap_or((w as f64 / 2.0, h as f64 / 2.0)))
        .collect();
    // Each symbol's patch from the frame where the arm is farthest from its goal, centred
    // on the object near the goal's projection: the pixels of a window around it that
    // differ most from the window's median colour (the table). The offset from the goal's
    // projection to that centre is kept, so pasted patches sit where the object would.
    let chosen: Vec<&std::sync::Arc<Frame>> = goal_uv
        .iter()
        .map(|&(u, v)| {
            frames
                .iter()
                .max_by(|a, b| {
                    let d = |f: &Frame| {
                        tool_uv(f).map_or(0.0, |(x, y)| (x - u).powi(2) + (y - v).powi(2))
                    };
                    d(a).total_cmp(&d(b))
                })
                .expect("frames")
        })
        .collect();
    let chroma = |p: &[u8]| p.iter().max().unwrap() - p.iter().min().unwrap();
    let centres: Vec<(f64, f64)> = goal_uv
        .iter()
        .zip(&chosen)
        .map(|(&(u, v), f)| {
            let win = (3 * side).min(w).min(h);
            let (x0, y0) = patch_box(u, v, win, w, h);
            let px = |x: usize, y: usize| &f.rgb[(y * w + x) * 3..(y * w + x) * 3 + 3];
            // The most colourful pixels (objects are; table, floor and arm are not), the
            // one nearest the goal's projection, and the centre of its blob.
            let coloured: Vec<(usize, usize)> = (y0..y0 + win)
                .flat_map(|y| (x0..x0 + win).map(move |x| (x, y)))
                .filter(|&(x, y)| chroma(px(x, y)) > 110)
                .collect();
            let d2 = |(x, y): (usize, usize), (a, b): (f64, f64)| {
                (x as f64 - a).powi(2) + (y as f64 - b).powi(2)
            };
            match coloured
                .iter()
                .copied()
                .min_by(|&a, &b| d2(a, (u, v)).total_cmp(&d2(b, (u, v))))
            {
                Some(seed) => {
                    let blob: Vec<(usize, usize)> = coloured
                        .iter()
                        .copied()
                        .filter(|&p| d2(p, (seed.0 as f64, seed.1 as f64)) <= 64.0)
                        .collect();
                    let n = blob.len() as f64;
                    (
                        blob.iter().map(|p| p.0 as f64).sum::<f64>() / n,
                        blob.iter().map(|p| p.1 as f64).sum::<f64>() / n,
                    )
                }
                None => (u, v),
            }
        })
        .collect();
    let offsets: Vec<(f64, f64)> = centres
        .iter()
        .zip(&goal_uv)
        .map(|(c, g)| (c.0 - g.0, c.1 - g.1))
        .collect();
    let patches: Vec<Vec<u8>> = centres
        .iter()
        .zip(&chosen)
        .map(|(&(u, v), f)| {
            let (x0, y0) = patch_box(u, v, side, w, h);
            let mut p = Vec::with_capacity(side * side * 3);
            for y in y0..y0 + side {
                p.extend_from_slice(&f.rgb[(y * w + x0) * 3..(y * w + x0 + side) * 3]);
            }
            p
        })
        .collect();
    // Backgrounds: demo frames with every object's region filled with its border's median.
    let fill_side = (side + 6).min(w).min(h);
    let backgrounds: Vec<Vec<u8>> = frames
        .iter()
        .map(|f| {
            let mut img = f.rgb.clone();
            for &(u, v) in &centres {
                let (x0, y0) = patch_box(u, v, fill_side, w, h);
                let fill = border_median(&f.rgb, w, x0, y0, fill_side);
                for y in y0..y0 + fill_side {
                    for x in x0..x0 + fill_side {
                        img[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&fill);
                    }
                }
            }
            img
        })
        .collect();
    Ok(Cutouts {
        width: w,
        height: h,
        side,
        goals,
        centres,
        offsets,
        patches,
        backgrounds,
    })
}

/// Training examples for every symbol of a run, by symbol (the paper's regression).
pub fn training_images(
    demo: &Demo,
    run: &RunSymbols,
    recipe: &Recipe,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<Vec<Example>>> {
    let cut = cutouts(demo, run, recipe)?;
    let cam = demo.camera.as_ref().expect("cutouts checked the camera");
    let robot = &demo.robot;
    let Cutouts {
        width: w,
        height: h,
        side,
        goals,
        centres,
        offsets,
        patches,
        backgrounds,
    } = cut;
    let ws = Workspace::of(robot, &goals, recipe.margin);
    let cam_uv = |x: f64, y: f64| cam.project(&Vector3::new(x, y, ws.z)).pixel();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(recipe.seed ^ 0x9a0d);
    let total = goals.len() * recipe.per_symbol;
    let mut out = vec![Vec::with_capacity(recipe.per_symbol); goals.len()];
    let paste = |img: &mut Vec<u8>, patch: &[u8], u: f64, v: f64| {
        let (x0, y0) = patch_box(u, v, side, w, h);
        for y in 0..side {
            img[((y0 + y) * w + x0) * 3..((y0 + y) * w + x0 + side) * 3]
                .copy_from_slice(&patch[y * side * 3..(y + 1) * side * 3]);
        }
    };
    let mut done = 0;
    for (s, goal) in goals.iter().enumerate() {
        for _ in 0..recipe.per_symbol {
            let mut img = backgrounds[rng.gen_range(0..backgrounds.len())].clone();
            // Distractors first, then the symbol's own patch on top, away from them.
            let mut placed: Vec<(f64, f64)> = Vec::new();
            let clear = |placed: &[(f64, f64)], uv: (f64, f64)| {
                uv.0 >= 0.0
                    && uv.1 >= 0.0
                    && uv.0 < w as f64
                    && uv.1 < h as f64
                    && placed.iter().all(|p| {
                        (p.0 - uv.0).abs() > side as f64 || (p.1 - uv.1).abs() > side as f64
                    })
            };
            // The symbol's own position: a workspace goal, solved by IK for its label.
            let (mut q, mut uv) = (goal.clone(), centres[s]);
            for _ in 0..100 {
                let (x, y) = (
                    rng.gen_range(ws.lo[0]..ws.hi[0]),
                    rng.gen_range(ws.lo[1]..ws.hi[1]),
                );
                if let Some(p) = cam_uv(x, y)
                    .map(|p| (p.0 + offsets[s].0, p.1 + offsets[s].1))
                    .filter(|&p| clear(&placed, p))
                {
                    // Where the IK cannot reach (x, y) its answer is the label, and the patch
                    // goes to that answer's projection: image and label always agree.
                    // (Drawing unreachable samples again was tried: 18.2 px median error
                    // against 9.8, as it leaves the edges of the table unseen.)
                    q = ws.goal_at(robot, x, y, goal);
                    uv = project(robot, cam, &q)
                        .map_or(p, |g| (g.0 + offsets[s].0, g.1 + offsets[s].1));
                    break;
                }
            }
            placed.push(uv);
            // Distractors: the other symbols' patches elsewhere (no label, so no IK).
            for (o, patch) in patches.iter().enumerate() {
                if o == s || !rng.gen_bool(0.8) {
                    continue;
                }
                for _ in 0..50 {
                    let (x, y) = (
                        rng.gen_range(ws.lo[0]..ws.hi[0]),
                        rng.gen_range(ws.lo[1]..ws.hi[1]),
                    );
                    if let Some(p) = cam_uv(x, y)
                        .map(|p| (p.0 + offsets[o].0, p.1 + offsets[o].1))
                        .filter(|&p| clear(&placed, p))
                    {
                        paste(&mut img, patch, p.0, p.1);
                        placed.push(p);
                        break;
                    }
                }
            }
            paste(&mut img, &patches[s], uv.0, uv.1);
            if let Some(dir) = std::env::var_os("FUNNEL_GROUNDING_DUMP") {
                if out[s].len() < 3 {
                    let path =
                        std::path::Path::new(&dir).join(format!("train-s{s}-{}.png", out[s].len()));
                    if let Ok(f) = std::fs::File::create(&path) {
                        let mut enc =
                            png::Encoder::new(std::io::BufWriter::new(f), w as u32, h as u32);
                        enc.set_color(png::ColorType::Rgb);
                        enc.set_depth(png::BitDepth::Eight);
                        if let Ok(mut wr) = enc.write_header() {
                            let _ = wr.write_image_data(&img);
                        }
                    }
                }
            }
            let frame = Frame {
                stamp_ns: 0,
                time: 0.0,
                width: w as u32,
                height: h as u32,
                rgb: img,
            };
            out[s].push((image_input(&frame), q));
            done += 1;
            if done % 64 == 0 || done == total {
                progress(done, total);
            }
        }
    }
    Ok(out)
}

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
