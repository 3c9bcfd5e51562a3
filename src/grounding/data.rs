//! What the grounding networks learn from: each symbol's object cut out of the frames
//! where the symbol is in force (patches about its goal's image projection), and the
//! training images and labels made of them.

use crate::attribution::image_input;
use crate::log::Demo;
use crate::log::Frame;
use crate::mend::{LoadOption, Mend};
use crate::robot::RobotModel;
use anyhow::{bail, Result};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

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

pub(super) fn project(
    robot: &RobotModel,
    cam: &crate::robot::CameraModel,
    q: &[f64],
) -> Option<(f64, f64)> {
    let p = cam.project(&robot.chain.tool_position(q));
    match p {
        crate::robot::Projection::Visible { u, v }
        | crate::robot::Projection::OutOfFrame { u, v } => Some((u, v)),
        crate::robot::Projection::Behind => None,
    }
}

/// A rectangle of pixels: (x0, y0, side).
pub(crate) fn patch_box(u: f64, v: f64, side: usize, w: usize, h: usize) -> (usize, usize) {
    let x0 = (u.round() as i64 - side as i64 / 2).clamp(0, (w - side) as i64) as usize;
    let y0 = (v.round() as i64 - side as i64 / 2).clamp(0, (h - side) as i64) as usize;
    (x0, y0)
}

/// The median colour, per channel, of the border of the `side` square at (x0, y0) of an
/// rgb8 image `w` pixels wide.
pub(crate) fn border_median(rgb: &[u8], w: usize, x0: usize, y0: usize, side: usize) -> [u8; 3] {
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

/// One training image (the network's 64x64 input) and its goal.
pub type Example = (Vec<f32>, Vec<f64>);
