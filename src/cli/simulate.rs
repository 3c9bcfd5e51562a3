use super::progress::Progress;
use crate::robot::RobotModel;
use crate::sim;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};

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
    #[arg(long, value_enum)]
    pub(crate) split: SuiteSplit,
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
    /// Number of demos made by people (leader-arm and 6-D mouse teleoperation,
    /// kinesthetic replay, early-switching proportional control), written after the arm
    /// demos.
    #[arg(long, default_value_t = sim::suite::HUMANS)]
    pub(crate) humans: usize,
}

#[derive(Args)]
pub(crate) struct ArmArgs {
    /// Output MCAP file.
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Bundled robot: ur5, panda, z1, pr2, so101, so100, xarm7, jaco2, baxter, ur3 or ur10.
    #[arg(long, default_value = "ur5")]
    pub(crate) robot: String,
    /// Speed profile of each move: minjerk, trapezoid, lag, via, mixed (one of those per
    /// move) or teleop (a person's aiming moves: overshoot, corrections, tremor at holds).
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
    #[arg(long, default_value = "0.8..4", value_parser = range)]
    pub(crate) move_seconds: (f64, f64),
    /// Seconds of rest at each goal, MIN..MAX (0..0 sets off again at once).
    #[arg(long, default_value = "0..1.5", value_parser = range)]
    pub(crate) rest_seconds: (f64, f64),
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
    /// Quantise positions to multiples of RAD, as servo encoders count (0.0015 is 2π/4096).
    #[arg(long, value_name = "RAD", default_value_t = 0.0)]
    pub(crate) quantum: f64,
    /// Share of messages repeating the previous positions under a new stamp.
    #[arg(long, value_name = "F", default_value_t = 0.0)]
    pub(crate) stale_rate: f64,
    /// Stalls of the link: this many gaps of 50-250 ms without messages.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub(crate) stalls: usize,
    /// Scatter each visit's goal by RAD (standard deviation per joint), as a person
    /// placing a revisited goal by hand does.
    #[arg(long, value_name = "RAD", default_value_t = 0.0)]
    pub(crate) scatter: f64,
    /// The robot from this URDF instead of a bundled one (its chain is the longest from
    /// the root; --robot still names it in the log's settings).
    #[arg(long, value_name = "FILE")]
    pub(crate) urdf: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) pace: PaceArgs,
}

/// Writing the log as a recorder would, for trying `--follow` without a robot.
#[derive(Args)]
pub(crate) struct PaceArgs {
    /// Write the log at the pace of the recording, a chunk at a time, flushed (as
    /// `ros2 bag record` does), so that `funnel run --follow` can read it as it grows.
    #[arg(long)]
    pub(crate) realtime: bool,
    /// With --realtime: this many times faster than real time.
    #[arg(long, value_name = "X", default_value_t = 1.0, requires = "realtime")]
    pub(crate) speed: f64,
    /// With --realtime: seconds of recording per chunk.
    #[arg(
        long,
        value_name = "SECS",
        default_value_t = 0.5,
        requires = "realtime"
    )]
    pub(crate) chunk_seconds: f64,
    /// How the log is stored: an MCAP file, or a rosbag2 sqlite3 bag (a new folder at
    /// --out, as ROS 2 Humble records by default).
    #[arg(long, value_enum, default_value = "mcap", conflicts_with = "realtime")]
    pub(crate) storage: Storage,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Storage {
    Mcap,
    Sqlite3,
}

impl PaceArgs {
    /// Write the log with `write` (which writes MCAP to the path it is given), stored as
    /// asked at `out`.
    pub(crate) fn write<T>(&self, out: &Path, write: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
        if self.storage == Storage::Mcap {
            return write(out);
        }
        if out.exists() {
            anyhow::bail!(
                "--out {}: exists; a sqlite3 bag is written to a new folder",
                out.display()
            );
        }
        let mut staged = out.as_os_str().to_owned();
        staged.push(".staging.mcap");
        let staged = std::path::PathBuf::from(staged);
        let written = write(&staged);
        let bagged = written.and_then(|v| {
            let log = crate::log::mcap_scan::LogData::open(&staged)?;
            crate::log::bag_writer::write_bag(&log, out, 1, false)?;
            Ok(v)
        });
        let _ = std::fs::remove_file(&staged);
        bagged
    }

    pub(crate) fn pace(&self) -> Result<Option<sim::Pace>> {
        if !self.realtime {
            return Ok(None);
        }
        let pace = sim::Pace {
            speed: self.speed,
            chunk_seconds: self.chunk_seconds,
        };
        pace.check().map_err(|e| {
            let flag = if e.to_string().contains("speed") {
                "--speed"
            } else {
                "--chunk-seconds"
            };
            anyhow::anyhow!("{flag}: {e}")
        })?;
        Ok(Some(pace))
    }
}

/// Settings every simulated task shares.
#[derive(Args)]
pub(crate) struct SimArgs {
    /// Output MCAP file.
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[command(flatten)]
    pub(crate) pace: PaceArgs,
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
    #[arg(long, default_value = "160x120", value_parser = size)]
    pub(crate) image_size: (u32, u32),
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
    /// Put this many blocks (0 to 5) on the table that the demonstrator never visits.
    #[arg(long, default_value_t = 0)]
    pub(crate) distractors: usize,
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

/// The flag that sets a simulator option, as the library's checks name it.
fn sim_flag(option: &str) -> Option<&'static str> {
    Some(match option {
        "velocity_noise_scale" => "--velocity-noise",
        "noise_scale" => "--noise-scale",
        "gain_scale" => "--gain-scale",
        "gain_spread" => "--gain-spread",
        "joint_rate_hz" | "rate_hz" => "--rate",
        "goal_separation" => "--goal-separation",
        "image_noise" => "--image-noise",
        "tower_shift" => "--randomize-towers",
        "blocks" => "--blocks",
        "randomize_objects" => "--randomize-objects",
        "distractors" => "--distractors",
        "switch_at" => "--switch-at",
        "image_every" => "--image-every",
        "image_size" => "--image-size",
        "goals" => "--goals",
        "robot" => "--robot",
        "shape" => "--shape",
        "stamp_jitter" => "--jitter",
        "drop_rate" => "--drop-rate",
        "encoder_noise" => "--encoder-noise",
        "move_seconds" => "--move-seconds",
        "rest_seconds" => "--rest-seconds",
        "quantum" => "--quantum",
        "stale_rate" => "--stale-rate",
        "stalls" => "--stalls",
        "scatter" => "--scatter",
        _ => return None,
    })
}

/// The library's check of simulator settings, with the flag to change.
fn checked<T>(opts: T, check: impl Fn(&T) -> Result<()>) -> Result<T> {
    check(&opts).map_err(|e| {
        let flag = crate::mend::knobs_of(&e).into_iter().find_map(|k| match k {
            crate::mend::Knob::Sim(option) => sim_flag(option),
            _ => None,
        });
        match flag {
            Some(flag) => anyhow::anyhow!("{flag}: {e}"),
            None => e,
        }
    })?;
    Ok(opts)
}

fn range(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("'{s}' is not MIN..MAX");
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    Ok((
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    ))
}

fn size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("'{s}' is not WxH");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    Ok((w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?))
}

fn parsed<T: std::str::FromStr<Err = String>>(flag: &str, s: &str) -> Result<T> {
    s.parse()
        .map_err(|e: String| anyhow::anyhow!("{flag}: {e}"))
}

impl ArmArgs {
    fn options(&self) -> Result<sim::ArmOptions> {
        Ok(sim::ArmOptions {
            seed: self.seed,
            robot: self.robot.clone(),
            profile: parsed("--profile", &self.profile)?,
            shape: parsed("--shape", &self.shape)?,
            goals: self.goals,
            moves: self.moves,
            rate_hz: self.rate,
            stamp_jitter: self.jitter,
            drop_rate: self.drop_rate,
            drop_burst: !self.no_drop_burst,
            encoder_noise: self.encoder_noise,
            velocities: !self.no_velocities,
            move_seconds: self.move_seconds,
            rest_seconds: self.rest_seconds,
            park: !self.no_park,
            gripper: self.gripper,
            description: !self.no_description,
            alphabetical: self.alphabetical,
            quantum: self.quantum,
            stale_rate: self.stale_rate,
            stalls: self.stalls,
            scatter: self.scatter,
            ..Default::default()
        })
    }
}

impl SimArgs {
    /// The settings every task shares; the task's own are filled in after.
    fn options(&self) -> Result<sim::InspectionOptions> {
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
            image_width: self.image_size.0,
            image_height: self.image_size.1,
            switch_at: self.switch_at,
            image_noise: self.image_noise,
            velocities: !self.no_velocities,
            ..Default::default()
        })
    }
}

impl InspectionArgs {
    pub(crate) fn options(&self) -> Result<sim::InspectionOptions> {
        let shape: sim::Shape = parsed("--shape", &self.shape)?;
        Ok(sim::InspectionOptions {
            randomize_objects: self.randomize_objects,
            distractors: self.distractors,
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
        let (goals, randomize_objects) = (self.blocks, self.randomize_towers);
        let shape = sim::Shape::Tower;
        Ok(sim::InspectionOptions {
            shape,
            goals,
            randomize_objects,
            moves: 0,
            ..self.sim.options()?
        })
    }
}

pub(crate) fn simulate(opts: sim::InspectionOptions, a: &SimArgs) -> Result<()> {
    eprintln!("simulating {} (seed {})...", opts.shape.name(), opts.seed);
    let opts = checked(opts, sim::InspectionOptions::check)?;
    let pace = a.pace.pace()?;
    let (scene, rec) = a
        .pace
        .write(&a.out, |out| sim::write_inspection_paced(out, &opts, pace))?;
    if let Some(p) = &a.preview {
        let n: usize = p[1]
            .parse()
            .context("--preview FILE N: N is a joint sample index")?;
        let file = std::path::Path::new(&p[0]);
        let i = rec
            .frames
            .iter()
            .rposition(|(s, _)| *s <= n)
            .context("no image at or before that sample")?;
        let robot = RobotModel::bundled_pr2_arm();
        let (w, h) = (scene.camera.width, scene.camera.height);
        sim::write_png(file, w, h, &rec.render_frame(&robot, &scene, i))?;
    }
    let size = crate::log::mcap_scan::log_files(&a.out)
        .map(|fs| {
            fs.iter()
                .filter_map(|f| std::fs::metadata(f).ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0);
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

pub(crate) fn simulate_arm(a: &ArmArgs) -> Result<()> {
    let rec = match &a.urdf {
        Some(path) => {
            let opts = checked(a.options()?, sim::ArmOptions::check_motion)?;
            let text = crate::robot::read_urdf_file(path)?;
            let pace = a.pace.pace()?;
            a.pace
                .write(&a.out, |out| sim::write_arm_urdf(out, &opts, &text, pace))
                .with_context(|| format!("simulating the robot of {}", path.display()))?
        }
        None => {
            let opts = checked(a.options()?, sim::ArmOptions::check)?;
            let pace = a.pace.pace()?;
            a.pace
                .write(&a.out, |out| sim::write_arm_paced(out, &opts, pace))?
        }
    };
    let moves = rec.truth.last().map_or(0, |t| t.segment + 1);
    let (n, d) = (rec.positions.len(), rec.joint_names.len());
    println!(
        "wrote {}: {n} joint samples of {d} joints, {moves} moves",
        a.out.display()
    );
    Ok(())
}

pub(crate) fn simulate_suite(a: SuiteArgs) -> Result<()> {
    let split = match a.split {
        SuiteSplit::Tuning => sim::suite::Split::Tuning,
        SuiteSplit::Heldout => sim::suite::Split::HeldOut,
    };
    let counts = sim::SuiteCounts {
        inspection: a.count,
        towers: a.towers,
        arms: a.arms,
        humans: a.humans,
    };
    let total = a.count + a.towers + a.arms + a.humans;
    let bar = Progress::bar("demos", total as u64);
    sim::write_suite(&a.out, split, counts, |i, n, line| {
        bar.note(i as u64, &format!("[{i}/{n}] {line}"))
    })?;
    bar.finish();
    println!(
        "wrote {total} {} demos ({} tower, {} arm, {} made by people) to {}",
        split.name(),
        a.towers,
        a.arms,
        a.humans,
        a.out.display()
    );
    Ok(())
}

/// Which suite: tuning (for choosing settings) or heldout (for reporting).
#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum SuiteSplit {
    Tuning,
    Heldout,
}
