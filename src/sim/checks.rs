//! The simulator's settings checked once, naming the setting that is out of range, and
//! the writers that record a task as a log (`funnel simulate`).

use super::{ArmOptions, InspectionOptions, Recording, Shape};
use crate::mend::{Knob, Mend};
use crate::robot::RobotModel;
use anyhow::{Context, Result};
use std::path::Path;

fn positive(name: &'static str, v: f64) -> Result<()> {
    if !(v.is_finite() && v > 0.0) {
        return Err(Mend::new(
            [Knob::Sim(name)],
            format!("{name} must be a positive number, got {v}"),
        )
        .into());
    }
    Ok(())
}

impl InspectionOptions {
    /// Every setting in its range (the tower task has its own: 2 to 6 blocks, towers
    /// moved by at most 0.1 m).
    pub fn check(&self) -> Result<()> {
        positive("gain_scale", self.gain_scale)?;
        positive("joint_rate_hz", self.joint_rate_hz)?;
        positive("goal_separation", self.goal_separation)?;
        if !(self.image_noise >= 0.0 && self.image_noise.is_finite()) {
            return Err(Mend::sim(
                "image_noise",
                format!("image_noise must be >= 0, got {}", self.image_noise),
            )
            .into());
        }
        for (name, v) in [
            ("noise_scale", self.noise_scale),
            ("velocity_noise_scale", self.velocity_noise_scale),
            ("gain_spread", self.gain_spread),
            ("randomize_objects", self.randomize_objects),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(
                    Mend::new([Knob::Sim(name)], format!("{name} must be >= 0, got {v}")).into(),
                );
            }
        }
        if !(self.switch_at > 0.0 && self.switch_at <= 1.0) {
            return Err(Mend::sim(
                "switch_at",
                format!("switch_at must be in (0, 1], got {}", self.switch_at),
            )
            .into());
        }
        if self.distractors > 5 {
            return Err(Mend::sim(
                "distractors",
                format!("distractors must be 0 to 5, got {}", self.distractors),
            )
            .into());
        }
        if self.distractors > 0 && self.shape == Shape::Tower {
            return Err(Mend::sim(
                "distractors",
                "the tower task has no distractors (distractors must be 0)",
            )
            .into());
        }
        if self.image_every == 0 {
            return Err(Mend::sim("image_every", "image_every must be at least 1").into());
        }
        let side = 8..=4096;
        if !side.contains(&self.image_width) || !side.contains(&self.image_height) {
            return Err(Mend::sim(
                "image_size",
                format!(
                    "the image must be 8 to 4096 pixels a side, got {}x{}",
                    self.image_width, self.image_height
                ),
            )
            .into());
        }
        if self.shape == Shape::Tower {
            if !(2..=6).contains(&self.goals) {
                return Err(Mend::sim(
                    "blocks",
                    format!("the tower task moves 2 to 6 blocks, got {}", self.goals),
                )
                .into());
            }
            if self.randomize_objects > 0.1 {
                return Err(Mend::sim(
                    "tower_shift",
                    format!(
                        "towers move by at most 0.1 m (randomize_objects), got {}",
                        self.randomize_objects
                    ),
                )
                .into());
            }
        } else if !(2..=10).contains(&self.goals) {
            return Err(Mend::sim(
                "goals",
                format!("goals must be 2 to 10, got {}", self.goals),
            )
            .into());
        }
        Ok(())
    }
}

impl ArmOptions {
    pub fn check(&self) -> Result<()> {
        if crate::robot::select::bundled(&self.robot).is_none() {
            return Err(Mend::sim(
                "robot",
                format!(
                    "robot '{}' is not a bundled robot ({})",
                    self.robot,
                    crate::robot::select::BUNDLED_SHORT.join(", ")
                ),
            )
            .into());
        }
        self.check_motion()
    }

    /// [`ArmOptions::check`] of everything but the robot (for a robot from a URDF).
    pub fn check_motion(&self) -> Result<()> {
        if self.shape == Shape::Inspection {
            return Err(Mend::sim("shape", "the inspection shape is the PR2 task of the inspection simulation; arm shapes are loop, patrol, sequence, nested, random").into());
        }
        if !(2..=10).contains(&self.goals) {
            return Err(Mend::sim(
                "goals",
                format!("goals must be 2 to 10, got {}", self.goals),
            )
            .into());
        }
        if !(self.rate_hz.is_finite() && (10.0..=2000.0).contains(&self.rate_hz)) {
            return Err(Mend::sim(
                "rate_hz",
                format!("rate_hz must be 10 to 2000 Hz, got {}", self.rate_hz),
            )
            .into());
        }
        for (name, v, hi) in [
            ("stamp_jitter", self.stamp_jitter, 0.2),
            ("drop_rate", self.drop_rate, 0.5),
            ("encoder_noise", self.encoder_noise, 0.1),
            ("quantum", self.quantum, 0.1),
            ("stale_rate", self.stale_rate, 0.5),
            ("scatter", self.scatter, 0.1),
        ] {
            if !(0.0..=hi).contains(&v) {
                return Err(Mend::new(
                    [Knob::Sim(name)],
                    format!("{name} must be in [0, {hi}], got {v}"),
                )
                .into());
            }
        }
        for (name, (lo, hi)) in [
            ("move_seconds", self.move_seconds),
            ("rest_seconds", self.rest_seconds),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
                return Err(Mend::new(
                    [Knob::Sim(name)],
                    format!("{name} must be MIN..MAX with 0 <= MIN <= MAX, got {lo}..{hi}"),
                )
                .into());
            }
        }
        if self.stalls > 20 {
            return Err(Mend::sim(
                "stalls",
                format!("stalls must be at most 20, got {}", self.stalls),
            )
            .into());
        }
        if self.move_seconds.0 < 0.05 {
            return Err(Mend::sim(
                "move_seconds",
                format!(
                    "moves take at least 0.05 s (move_seconds), got {}",
                    self.move_seconds.0
                ),
            )
            .into());
        }
        Ok(())
    }
}

/// Simulate the inspection (or tower) task and write it to `out`, with its settings
/// when they are not the defaults.
pub fn write_inspection(out: &Path, opts: &InspectionOptions) -> Result<(super::Scene, Recording)> {
    write_inspection_paced(out, opts, None)
}

/// [`write_inspection`] at the pace of the recording ([`super::Pace`]).
pub fn write_inspection_paced(
    out: &Path,
    opts: &InspectionOptions,
    pace: Option<super::Pace>,
) -> Result<(super::Scene, Recording)> {
    opts.check()?;
    let robot = RobotModel::bundled_pr2_arm();
    let (scene, rec) = super::simulate_inspection(&robot, opts);
    let params = (*opts != InspectionOptions::default())
        .then(|| serde_json::to_value(opts))
        .transpose()?;
    super::write_mcap_paced(
        out,
        &robot,
        Some(crate::robot::PR2_ARM_URDF),
        &scene,
        &rec,
        params,
        pace,
    )?;
    Ok((scene, rec))
}

/// Simulate an arm with a trajectory controller and write it to `out`.
pub fn write_arm(out: &Path, opts: &ArmOptions) -> Result<Recording> {
    write_arm_paced(out, opts, None)
}

/// [`write_arm`] at the pace of the recording ([`super::Pace`]).
pub fn write_arm_paced(
    out: &Path,
    opts: &ArmOptions,
    pace: Option<super::Pace>,
) -> Result<Recording> {
    opts.check()?;
    let bundled = crate::robot::select::bundled(&opts.robot).context("a bundled robot")?;
    let robot = RobotModel::bundled(&opts.robot)?;
    let (scene, rec) = super::simulate_arm(&robot, opts);
    let mut params = serde_json::to_value(opts)?;
    params["shape"] = serde_json::Value::String(format!("arm-{}", opts.profile.name()));
    params["program_shape"] = serde_json::Value::String(opts.shape.name().into());
    let description = opts.description.then_some(bundled.text);
    super::write_mcap_paced(out, &robot, description, &scene, &rec, Some(params), pace)?;
    Ok(rec)
}

/// [`write_arm_paced`] for the robot of a URDF (its chain chosen from the file, see
/// [`RobotModel::from_urdf_str`]), written on /robot_description when the options say so.
pub fn write_arm_urdf(
    out: &Path,
    opts: &ArmOptions,
    urdf_text: &str,
    pace: Option<super::Pace>,
) -> Result<Recording> {
    opts.check_motion()?;
    let robot = RobotModel::from_urdf_str(urdf_text, None)?;
    let (scene, rec) = super::simulate_arm(&robot, opts);
    let mut params = serde_json::to_value(opts)?;
    params["shape"] = serde_json::Value::String(format!("arm-{}", opts.profile.name()));
    params["program_shape"] = serde_json::Value::String(opts.shape.name().into());
    let description = opts.description.then_some(urdf_text);
    super::write_mcap_paced(out, &robot, description, &scene, &rec, Some(params), pace)?;
    Ok(rec)
}

/// How many demos of each kind a suite holds.
#[derive(Debug, Clone, Copy)]
pub struct SuiteCounts {
    pub inspection: usize,
    pub towers: usize,
    pub arms: usize,
    pub humans: usize,
}

/// Write an evaluation suite into `out`; `progress(done, total, line)` after each demo.
/// Each demo is written under a temporary name and renamed, so an interrupted run leaves
/// no half-written demo in the suite.
pub fn write_suite(
    out: &Path,
    split: super::suite::Split,
    counts: SuiteCounts,
    mut progress: impl FnMut(usize, usize, &str),
) -> Result<()> {
    use super::suite;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let total = counts.inspection + counts.towers + counts.arms + counts.humans;
    let first_arm = counts.inspection + counts.towers;
    for i in 0..total {
        let (path, samples, moves) = if i >= first_arm {
            let opts = if i >= first_arm + counts.arms {
                suite::draw_human(split, i - first_arm - counts.arms)
            } else {
                suite::draw_arm(split, i - first_arm)
            };
            let path = out.join(suite::arm_file_name(i, &opts));
            let rec = write_arm(&path.with_extension("mcap.part"), &opts)?;
            (
                path,
                rec.positions.len(),
                rec.truth.last().map_or(0, |t| t.segment + 1),
            )
        } else {
            let opts = if i < counts.inspection {
                suite::draw(split, i)
            } else {
                suite::draw_tower(split, i - counts.inspection)
            };
            let path = out.join(suite::file_name(i, &opts));
            let (_, rec) = write_inspection(&path.with_extension("mcap.part"), &opts)?;
            (path, rec.positions.len(), rec.visits.len())
        };
        let tmp = path.with_extension("mcap.part");
        std::fs::rename(&tmp, &path).with_context(|| format!("cannot rename {}", tmp.display()))?;
        progress(
            i + 1,
            total,
            &format!("{}: {samples} samples, {moves} moves", path.display()),
        );
    }
    Ok(())
}

/// Write an RGB image as a PNG (a preview of a simulated frame).
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(rgb)?;
    Ok(())
}
