#![allow(unused_imports)]
use super::*;
use crate::log::{self, LoadOptions, TopicOverrides};
use crate::robot::{ChainSpec, RobotModel};
use crate::sim;
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Subcommand)]
pub(crate) enum SimTask {
    /// A PR2 visiting objects on a table: by default the paper's running example (four
    /// blocks and a duck, reversing at the duck); `--shape` and `--goals` give others.
    Inspection(InspectionArgs),
    /// The paper's tower task: the PR2 moves blocks from one tower to another with its
    /// gripper (above block, lower, close, lift, above goal, lower, open, raise); the
    /// gripper joint is in the log, and each stage of each block move is a controller.
    Tower(TowerArgs),
    /// An arm with a trajectory controller, as ROS 2 users record one: a UR5, Franka
    /// Panda, Unitree Z1 or the PR2 arm moving between joint-space goals with minimum-jerk,
    /// trapezoidal, lagging-servo or curved via-point profiles, resting at each goal, from
    /// a park pose, optionally closing and opening its gripper while the arm rests; stamp
    /// jitter, drops, encoder noise, the driver's joint order.
    Arm(ArmArgs),
    /// Write an evaluation suite: demos whose settings are drawn over the ranges real
    /// demonstrations vary in (rate, noise, gains, early switches, shapes, joints), then
    /// tower-task demos drawn the same way.
    Suite(SuiteArgs),
}

#[derive(Args)]
pub(crate) struct SuiteArgs {
    /// Which suite: tuning (for choosing settings) or heldout (for reporting).
    #[arg(long, value_parser = clap::value_parser!(String))]
    pub(crate) split: String,
    /// Output folder.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Number of demos of the inspection task's shapes.
    #[arg(long, default_value_t = 42)]
    pub(crate) count: usize,
    /// Number of tower-task demos, written after them.
    #[arg(long, default_value_t = sim::suite::TOWERS)]
    pub(crate) towers: usize,
    /// Number of arm demos (other robots, trajectory profiles, rests, grippers), written
    /// after the tower demos.
    #[arg(long, default_value_t = sim::suite::ARMS)]
    pub(crate) arms: usize,
}

#[derive(Args)]
pub(crate) struct ArmArgs {
    /// Output MCAP file.
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Bundled robot: ur5, panda, z1 or pr2.
    #[arg(long, default_value = "ur5")]
    pub(crate) robot: String,
    /// Speed profile of each move: minjerk, trapezoid, lag, via or mixed (one per move).
    #[arg(long, default_value = "mixed")]
    pub(crate) profile: String,
    /// Program shape over the goals: loop, patrol, sequence, nested or random.
    #[arg(long, default_value = "loop")]
    pub(crate) shape: String,
    /// Distinct goals, 2 to 10.
    #[arg(long, default_value_t = 4)]
    pub(crate) goals: usize,
    /// Visits (0: the shape's default).
    #[arg(long, default_value_t = 0)]
    pub(crate) moves: usize,
    /// Joint-state rate in Hz.
    #[arg(long, default_value_t = 250.0)]
    pub(crate) rate: f64,
    /// Stamp jitter as a share of the sample interval.
    #[arg(long, default_value_t = 0.02)]
    pub(crate) jitter: f64,
    /// Share of messages dropped at random.
    #[arg(long, default_value_t = 0.01)]
    pub(crate) drop_rate: f64,
    /// No burst of dropped messages.
    #[arg(long)]
    pub(crate) no_drop_burst: bool,
    /// Encoder noise (radians, standard deviation).
    #[arg(long, default_value_t = 3e-4)]
    pub(crate) encoder_noise: f64,
    /// Seconds per move, MIN..MAX.
    #[arg(long, default_value = "0.8..4")]
    pub(crate) move_seconds: String,
    /// Seconds of rest at each goal, MIN..MAX (0..0 sets off again at once).
    #[arg(long, default_value = "0..1.5")]
    pub(crate) rest_seconds: String,
    /// Set off from the start pose at once rather than resting at it first (a park pose).
    #[arg(long)]
    pub(crate) no_park: bool,
    /// Close and open the gripper (panda, z1) while the arm rests after each move.
    #[arg(long)]
    pub(crate) gripper: bool,
    /// Leave velocities out of the joint messages.
    #[arg(long)]
    pub(crate) no_velocities: bool,
    /// Leave the robot description out of the log.
    #[arg(long)]
    pub(crate) no_description: bool,
    /// List joints alphabetically in the messages, as the UR driver does.
    #[arg(long)]
    pub(crate) alphabetical: bool,
}

pub(crate) fn parse_range(flag: &str, s: &str) -> Result<(f64, f64)> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| anyhow::anyhow!("{flag} takes MIN..MAX, got '{s}'"))?;
    let (a, b): (f64, f64) = (
        a.trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("{flag}: '{a}' is not a number"))?,
        b.trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("{flag}: '{b}' is not a number"))?,
    );
    if !(a.is_finite() && b.is_finite() && a >= 0.0 && a <= b) {
        anyhow::bail!("{flag} takes MIN..MAX with 0 <= MIN <= MAX, got '{s}'");
    }
    Ok((a, b))
}

impl ArmArgs {
    pub(crate) fn options(&self) -> Result<sim::ArmOptions> {
        if crate::robot::select::bundled(&self.robot).is_none() {
            anyhow::bail!(
                "--robot: '{}' is not a bundled robot (ur5, panda, z1, pr2)",
                self.robot
            );
        }
        let profile: sim::Profile = self
            .profile
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--profile: {e}"))?;
        let shape: sim::Shape = self
            .shape
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--shape: {e}"))?;
        if shape == sim::Shape::Inspection {
            anyhow::bail!("--shape: inspection is the PR2 task of `simulate inspection`; arm shapes are loop, patrol, sequence, nested, random");
        }
        if !(2..=10).contains(&self.goals) {
            anyhow::bail!("--goals must be 2 to 10, got {}", self.goals);
        }
        if !(self.rate.is_finite() && (10.0..=2000.0).contains(&self.rate)) {
            anyhow::bail!("--rate must be 10 to 2000 Hz, got {}", self.rate);
        }
        if !(0.0..=0.2).contains(&self.jitter)
            || !(0.0..=0.5).contains(&self.drop_rate)
            || !(0.0..=0.1).contains(&self.encoder_noise)
        {
            anyhow::bail!("--jitter must be in [0, 0.2], --drop-rate in [0, 0.5] and --encoder-noise in [0, 0.1]");
        }
        let move_seconds = parse_range("--move-seconds", &self.move_seconds)?;
        if move_seconds.0 < 0.05 {
            anyhow::bail!("--move-seconds: moves take at least 0.05 s");
        }
        Ok(sim::ArmOptions {
            seed: self.seed,
            robot: self.robot.clone(),
            profile,
            shape,
            goals: self.goals,
            moves: self.moves,
            rate_hz: self.rate,
            stamp_jitter: self.jitter,
            drop_rate: self.drop_rate,
            drop_burst: !self.no_drop_burst,
            encoder_noise: self.encoder_noise,
            velocities: !self.no_velocities,
            move_seconds,
            rest_seconds: parse_range("--rest-seconds", &self.rest_seconds)?,
            park: !self.no_park,
            gripper: self.gripper,
            description: !self.no_description,
            alphabetical: self.alphabetical,
            ..Default::default()
        })
    }
}

pub(crate) fn simulate_arm(a: &ArmArgs) -> Result<()> {
    let opts = a.options()?;
    let (path, rec) = write_arm_demo(&a.out, &opts)?;
    println!(
        "wrote {}: {} joint samples of {} joints, {} moves",
        path.display(),
        rec.positions.len(),
        rec.joint_names.len(),
        rec.truth.last().map_or(0, |t| t.segment + 1)
    );
    Ok(())
}

pub(crate) fn write_arm_demo(
    out: &std::path::Path,
    opts: &sim::ArmOptions,
) -> Result<(PathBuf, sim::Recording)> {
    let bundled = crate::robot::select::bundled(&opts.robot).context("a bundled robot")?;
    let robot = RobotModel::bundled(&opts.robot)?;
    let (scene, rec) = sim::simulate_arm(&robot, opts);
    let mut params = serde_json::to_value(opts)?;
    params["shape"] = serde_json::Value::String(format!("arm-{}", opts.profile.name()));
    params["program_shape"] = serde_json::Value::String(opts.shape.name().into());
    sim::write_mcap_with(
        out,
        &robot,
        opts.description.then_some(bundled.text),
        &scene,
        &rec,
        Some(params),
    )?;
    Ok((out.to_path_buf(), rec))
}

/// Settings every simulated task shares.
#[derive(Args)]
pub(crate) struct SimArgs {
    /// Output MCAP file.
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Multiply measurement and actuation noise.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) noise_scale: f64,
    /// Multiply the velocity measurement noise (on top of --noise-scale).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) velocity_noise: f64,
    /// Multiply every controller gain.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) gain_scale: f64,
    /// Vary the gain per visit by a log-uniform factor in [1/(1+S), 1+S].
    #[arg(long, default_value_t = 0.0)]
    pub(crate) gain_spread: f64,
    /// Switch to the next goal after covering this fraction of the way (1: on arrival).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) switch_at: f64,
    /// Joint sample rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub(crate) rate: f64,
    /// One image every this many joint samples.
    #[arg(long, default_value_t = 3)]
    pub(crate) image_every: usize,
    /// Camera frames per second (overrides --image-every).
    #[arg(long)]
    pub(crate) fps: Option<f64>,
    /// Camera image size, WxH.
    #[arg(long, default_value = "160x120")]
    pub(crate) image_size: String,
    /// Record no camera.
    #[arg(long)]
    pub(crate) no_images: bool,
    /// Leave joint velocities out of the JointState messages (as many recorders do).
    #[arg(long)]
    pub(crate) no_velocities: bool,
    /// Camera sensor noise, standard deviation in 8-bit levels.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) image_noise: f64,
    /// Also write the image at joint sample N as a PNG, to check the scene by eye.
    #[arg(long, value_names = ["FILE", "N"], num_args = 2)]
    pub(crate) preview: Option<Vec<String>>,
}

#[derive(Args)]
pub(crate) struct InspectionArgs {
    #[command(flatten)]
    pub(crate) sim: SimArgs,
    /// Program the demonstrator follows: inspection, loop, patrol, sequence, nested, random.
    #[arg(long, default_value = "inspection")]
    pub(crate) shape: String,
    /// Distinct goals (objects) for shapes other than inspection, 2 to 10.
    #[arg(long, default_value_t = 5)]
    pub(crate) goals: usize,
    /// Least distance between generated objects, metres.
    #[arg(long, default_value_t = 0.12)]
    pub(crate) goal_separation: f64,
    /// Jitter object positions by up to this many metres (training scenes).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) randomize_objects: f64,
    /// Number of moves the demonstrator makes (default: the shape's own length).
    #[arg(long)]
    pub(crate) moves: Option<usize>,
    /// List this many extra joints that never move (as a full robot's joint_states does).
    #[arg(long, default_value_t = 0)]
    pub(crate) extra_joints: usize,
    /// List the joints in a shuffled order.
    #[arg(long)]
    pub(crate) shuffle_joints: bool,
}

#[derive(Args)]
pub(crate) struct TowerArgs {
    #[command(flatten)]
    pub(crate) sim: SimArgs,
    /// Blocks on the first tower, 2 to 6 (the paper's demo moved four).
    #[arg(long, default_value_t = 4)]
    pub(crate) blocks: usize,
    /// Jitter both towers' positions by up to this many metres.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) randomize_towers: f64,
}

impl SimArgs {
    /// The settings shared by every task, checked; task settings are filled in after.
    pub(crate) fn options(&self) -> Result<sim::InspectionOptions> {
        let positive = |name: &str, v: f64| -> Result<()> {
            if !(v.is_finite() && v > 0.0) {
                anyhow::bail!("{name} must be a positive number, got {v}");
            }
            Ok(())
        };
        positive("--gain-scale", self.gain_scale)?;
        positive("--rate", self.rate)?;
        if !(self.image_noise >= 0.0 && self.image_noise.is_finite()) {
            anyhow::bail!("--image-noise must be >= 0, got {}", self.image_noise);
        }
        if !(self.noise_scale >= 0.0 && self.velocity_noise >= 0.0 && self.gain_spread >= 0.0) {
            anyhow::bail!("--noise-scale, --velocity-noise and --gain-spread must be >= 0");
        }
        if !(self.switch_at > 0.0 && self.switch_at <= 1.0) {
            anyhow::bail!("--switch-at must be in (0, 1], got {}", self.switch_at);
        }
        if self.image_every == 0 {
            anyhow::bail!("--image-every must be at least 1");
        }
        let (w, h) = self
            .image_size
            .split_once('x')
            .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
            .filter(|(w, h)| (8..=4096).contains(w) && (8..=4096).contains(h))
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "--image-size takes WxH with sides 8 to 4096, got '{}'",
                    self.image_size
                )
            })?;
        let image_every = match self.fps {
            Some(f) if f.is_finite() && f > 0.0 => ((self.rate / f).round() as usize).max(1),
            Some(f) => anyhow::bail!("--fps must be a positive number, got {f}"),
            None => self.image_every,
        };
        Ok(sim::InspectionOptions {
            seed: self.seed,
            noise_scale: self.noise_scale,
            velocity_noise_scale: self.velocity_noise,
            gain_scale: self.gain_scale,
            gain_spread: self.gain_spread,
            joint_rate_hz: self.rate,
            image_every,
            images: !self.no_images,
            image_width: w,
            image_height: h,
            switch_at: self.switch_at,
            image_noise: self.image_noise,
            velocities: !self.no_velocities,
            ..Default::default()
        })
    }
}

impl InspectionArgs {
    /// The simulator's options, checked.
    pub(crate) fn options(&self) -> Result<sim::InspectionOptions> {
        let shape: sim::Shape = self
            .shape
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--shape: {e}"))?;
        if !(self.goal_separation.is_finite() && self.goal_separation > 0.0) {
            anyhow::bail!(
                "--goal-separation must be a positive number, got {}",
                self.goal_separation
            );
        }
        if !(self.randomize_objects >= 0.0) {
            anyhow::bail!(
                "--randomize-objects must be >= 0, got {}",
                self.randomize_objects
            );
        }
        if !(2..=10).contains(&self.goals) {
            anyhow::bail!("--goals must be 2 to 10, got {}", self.goals);
        }
        Ok(sim::InspectionOptions {
            randomize_objects: self.randomize_objects,
            moves: self.moves.unwrap_or(if shape == sim::Shape::Inspection {
                sim::MOVES
            } else {
                0
            }),
            shape,
            goals: self.goals,
            goal_separation: self.goal_separation,
            extra_joints: self.extra_joints,
            shuffle_joints: self.shuffle_joints,
            ..self.sim.options()?
        })
    }
}

impl TowerArgs {
    pub(crate) fn options(&self) -> Result<sim::InspectionOptions> {
        if !(2..=6).contains(&self.blocks) {
            anyhow::bail!("--blocks must be 2 to 6, got {}", self.blocks);
        }
        if !(self.randomize_towers >= 0.0 && self.randomize_towers <= 0.1) {
            anyhow::bail!(
                "--randomize-towers must be 0 to 0.1 metres, got {}",
                self.randomize_towers
            );
        }
        Ok(sim::InspectionOptions {
            shape: sim::Shape::Tower,
            goals: self.blocks,
            randomize_objects: self.randomize_towers,
            moves: 0,
            ..self.sim.options()?
        })
    }
}

pub(crate) fn simulate(opts: sim::InspectionOptions, a: &SimArgs) -> Result<()> {
    let robot = RobotModel::bundled_pr2_arm();
    eprintln!("simulating {} (seed {})...", opts.shape.name(), opts.seed);
    let (scene, rec) = sim::simulate_inspection(&robot, &opts);
    let params = (opts != sim::InspectionOptions::default()).then_some(&opts);
    sim::write_mcap(
        &a.out,
        &robot,
        crate::robot::PR2_ARM_URDF,
        &scene,
        &rec,
        params,
    )?;
    if let Some(p) = &a.preview {
        let n: usize = p[1]
            .parse()
            .context("--preview FILE N: N is a joint sample index")?;
        let i = rec
            .frames
            .iter()
            .rposition(|(s, _)| *s <= n)
            .context("no image at or before that sample")?;
        write_png(
            std::path::Path::new(&p[0]),
            scene.camera.width,
            scene.camera.height,
            &rec.render_frame(&robot, &scene, i),
        )?;
    }
    let size = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {}: {} joint samples, {} images, {} moves, {:.1} MB",
        a.out.display(),
        rec.positions.len(),
        rec.frames.len(),
        rec.visits.len(),
        size as f64 / 1e6
    );
    Ok(())
}

pub(crate) fn simulate_suite(a: SuiteArgs) -> Result<()> {
    let split: sim::suite::Split = a
        .split
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--split: {e}"))?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let robot = RobotModel::bundled_pr2_arm();
    let total = a.count + a.towers + a.arms;
    for i in 0..total {
        // Written under a temporary name and renamed, so an interrupted run leaves no
        // half-written demo in the suite.
        if i >= a.count + a.towers {
            let opts = sim::suite::draw_arm(split, i - a.count - a.towers);
            let path = a.out.join(sim::suite::arm_file_name(i, &opts));
            let tmp = path.with_extension("mcap.part");
            let (_, rec) = write_arm_demo(&tmp, &opts)?;
            std::fs::rename(&tmp, &path)
                .with_context(|| format!("cannot rename {}", tmp.display()))?;
            eprintln!(
                "[{}/{}] {}: {} samples, {} moves",
                i + 1,
                total,
                path.display(),
                rec.positions.len(),
                rec.truth.last().map_or(0, |t| t.segment + 1)
            );
            continue;
        }
        let opts = if i < a.count {
            sim::suite::draw(split, i)
        } else {
            sim::suite::draw_tower(split, i - a.count)
        };
        let path = a.out.join(sim::suite::file_name(i, &opts));
        let (scene, rec) = sim::simulate_inspection(&robot, &opts);
        let tmp = path.with_extension("mcap.part");
        sim::write_mcap(
            &tmp,
            &robot,
            crate::robot::PR2_ARM_URDF,
            &scene,
            &rec,
            Some(&opts),
        )?;
        std::fs::rename(&tmp, &path).with_context(|| format!("cannot rename {}", tmp.display()))?;
        eprintln!(
            "[{}/{}] {}: {} samples, {} moves",
            i + 1,
            total,
            path.display(),
            rec.positions.len(),
            rec.visits.len()
        );
    }
    println!(
        "wrote {} {} demos ({} tower, {} arm) to {}",
        total,
        split.name(),
        a.towers,
        a.arms,
        a.out.display()
    );
    Ok(())
}

pub(crate) fn write_png(path: &std::path::Path, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(rgb)?;
    Ok(())
}
