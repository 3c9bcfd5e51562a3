//! How the simulated arm moves from goal to goal: a trajectory controller's smooth
//! references, or a person teleoperating (bell-shaped reaches, corrections, tremor),
//! played sample by sample.

use super::options::Profile;
use crate::robot::RobotModel;
use rand::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;
/// A joint's usable span for goals: inside its limits, at most ±2 rad around the middle.
pub(super) fn span(robot: &RobotModel, j: usize) -> (f64, f64) {
    let joints: Vec<&crate::robot::ChainJoint> =
        robot.chain.joints.iter().chain(&robot.end_joints).collect();
    match joints[j].limits {
        Some((lo, hi)) => {
            let mid = 0.5 * (lo + hi);
            let half = (0.4 * (hi - lo)).min(2.0);
            (mid - half, mid + half)
        }
        None => (-2.0, 2.0),
    }
}

/// Where a move is at time `t` since it began (clamped at its end), for the reference
/// profiles; the lagging servo filters the trapezoid afterwards.
pub(super) fn reference(
    profile: Profile,
    from: &[f64],
    to: &[f64],
    via: &[f64],
    accel_share: f64,
    duration: f64,
    t: f64,
) -> Vec<f64> {
    let tau = (t / duration).clamp(0.0, 1.0);
    let minjerk = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
    match profile {
        Profile::MinJerk
        | Profile::Mixed
        | Profile::Teleop
        | Profile::Mouse
        | Profile::Kinesthetic
        | Profile::Proportional => from
            .iter()
            .zip(to)
            .map(|(a, b)| a + (b - a) * minjerk)
            .collect(),
        Profile::Trapezoid | Profile::Lag => {
            // Ramps of `accel_share` of the time each way; cruise speed so that the area is 1.
            let f = accel_share;
            let v = 1.0 / (1.0 - f);
            let s = if tau < f {
                0.5 * v / f * tau * tau
            } else if tau <= 1.0 - f {
                0.5 * v * f + v * (tau - f)
            } else {
                let r = 1.0 - tau;
                1.0 - 0.5 * v / f * r * r
            };
            from.iter().zip(to).map(|(a, b)| a + (b - a) * s).collect()
        }
        Profile::Via => (0..from.len())
            .map(|j| {
                let s = minjerk;
                (1.0 - s) * (1.0 - s) * from[j] + 2.0 * (1.0 - s) * s * via[j] + s * s * to[j]
            })
            .collect(),
    }
}

/// A cubic Hermite move in time from `a` (velocity `va`) to `b` (velocity `vb`) over
/// `duration` seconds, held at `b` after.
pub(super) fn hermite(
    a: &[f64],
    va: &[f64],
    b: &[f64],
    vb: &[f64],
    duration: f64,
    t: f64,
) -> Vec<f64> {
    let tau = (t / duration).clamp(0.0, 1.0);
    let (t2, t3) = (tau * tau, tau * tau * tau);
    let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
    let h10 = t3 - 2.0 * t2 + tau;
    let h01 = -2.0 * t3 + 3.0 * t2;
    let h11 = t3 - t2;
    (0..a.len())
        .map(|j| h00 * a[j] + h10 * duration * va[j] + h01 * b[j] + h11 * duration * vb[j])
        .collect()
}

/// One teleoperated move as a sum of overlapping minimum-jerk sub-movements (the model of
/// human aiming movements: a primary move that misses, corrections launched before it
/// ends), with a jerky time course and tremor and drift on top.
pub(super) struct Teleop {
    /// (start, duration, displacement) of each sub-movement.
    subs: Vec<(f64, f64, Vec<f64>)>,
    /// Speed wobble: time runs as t + a sin(2π f t) / (2π f).
    wobble: (f64, f64),
    /// Per joint: tremor amplitude (rad), its frequency (Hz) and phase.
    tremor: Vec<(f64, f64, f64)>,
    /// Per joint: drift rate (rad/s) while holding, bounded by the move's end.
    drift: Vec<f64>,
    /// The primary sub-movement's bow off the straight joint path (a 6-D mouse moves the
    /// tool in Cartesian space, so the joints follow curves): added as bow · sin(πτ).
    bow: Vec<f64>,
    arm: usize,
}

impl Teleop {
    fn draw(
        rng: &mut Xoshiro256PlusPlus,
        from: &[f64],
        to: &[f64],
        arm: usize,
        duration: f64,
        mouse: bool,
    ) -> Self {
        let dof = from.len();
        let dist: f64 = (0..arm)
            .map(|j| (to[j] - from[j]).powi(2))
            .sum::<f64>()
            .sqrt();
        // The primary move's end: off the goal by 5-15% of the distance along the way
        // (over or under) and by a direction error across it.
        let along = rng.gen_range(-0.15..0.15);
        let miss = |rng: &mut Xoshiro256PlusPlus, scale: f64| -> Vec<f64> {
            (0..dof)
                .map(|j| {
                    if j < arm {
                        to[j]
                            + along * scale * (to[j] - from[j])
                            + rng.gen_range(-1.0..1.0) * 0.04 * scale * dist / (arm as f64).sqrt()
                    } else {
                        to[j]
                    }
                })
                .collect()
        };
        let first = miss(rng, 1.0);
        let corrections = rng.gen_range(1..=2);
        let mut ends = vec![first];
        if corrections == 2 {
            ends.push(miss(rng, 0.3));
        }
        ends.push(to.to_vec());
        let mut subs = Vec::new();
        let (mut start, mut d) = (0.0, 0.75 * duration);
        let mut prev = from.to_vec();
        for end in ends {
            let disp: Vec<f64> = end.iter().zip(&prev).map(|(a, b)| a - b).collect();
            subs.push((start, d, disp));
            start += rng.gen_range(0.6..0.85) * d;
            d *= rng.gen_range(0.35..0.6);
            prev = end;
        }
        let tremor = (0..dof)
            .map(|j| {
                let a = if j < arm && !mouse {
                    rng.gen_range(0.5e-3..2e-3)
                } else {
                    0.0
                };
                (
                    a,
                    rng.gen_range(6.0..10.0),
                    rng.gen_range(0.0..std::f64::consts::TAU),
                )
            })
            .collect();
        // A mouse creeps at 0.5-2% of the move's mean speed; a hand drifts by a few mrad/s.
        let creep = rng.gen_range(0.005..0.02) * dist / duration / (arm as f64).sqrt();
        let drift = (0..dof)
            .map(|j| match (j < arm, mouse) {
                (false, _) => 0.0,
                (true, false) => rng.gen_range(-4e-3..4e-3),
                (true, true) => creep * rng.gen_range(-1.0..1.0),
            })
            .collect();
        let bow_size = if mouse {
            rng.gen_range(0.15..0.35) * dist
        } else {
            0.0
        };
        let dir: Vec<f64> = (0..dof)
            .map(|j| {
                if j < arm {
                    rng.gen_range(-1.0..1.0)
                } else {
                    0.0
                }
            })
            .collect();
        let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-9);
        let bow = dir.iter().map(|d| bow_size * d / norm).collect();
        Teleop {
            subs,
            wobble: (rng.gen_range(0.1..0.3), rng.gen_range(0.8..2.5)),
            tremor,
            drift,
            bow,
            arm,
        }
    }

    /// When the last sub-movement ends (in the move's own time, before the wobble).
    fn end(&self) -> f64 {
        let (a, f) = self.wobble;
        let end = self.subs.iter().map(|(s, d, _)| s + d).fold(0.0, f64::max);
        // Time runs as t + a sin(wt)/w: at most a/w ahead or behind.
        end + a / (std::f64::consts::TAU * f)
    }

    /// Where the arm is `t` seconds after the move began (`from` its start).
    fn at(&self, from: &[f64], t: f64) -> Vec<f64> {
        let (a, f) = self.wobble;
        let w = std::f64::consts::TAU * f;
        let tw = t + a * (w * t).sin() / w;
        let mut q = from.to_vec();
        for (i, (start, d, disp)) in self.subs.iter().enumerate() {
            let tau = ((tw - start) / d).clamp(0.0, 1.0);
            let s = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
            for (x, dx) in q.iter_mut().zip(disp) {
                *x += dx * s;
            }
            if i == 0 {
                let bump = (std::f64::consts::PI * s).sin();
                for (x, b) in q.iter_mut().zip(&self.bow) {
                    *x += b * bump;
                }
            }
        }
        let held = (t - self.end()).clamp(0.0, 3.0);
        for j in 0..self.arm {
            let (amp, hz, phase) = self.tremor[j];
            q[j] += amp * (std::f64::consts::TAU * hz * t + phase).sin() + self.drift[j] * held;
        }
        q
    }
}

/// How the plan is played: the sample period, the arm's joints (and a gripper's), and the
/// labels that mark the gripper's moves.
pub(super) struct Motion {
    pub(super) dt: f64,
    pub(super) arm: usize,
    pub(super) dof: usize,
    pub(super) gripper_labels: (usize, usize),
}

/// Where the arm is while the plan plays.
pub(super) struct Played {
    q: Vec<f64>,
    v: Vec<f64>,
    samples: Vec<Sample>,
    /// A lagging servo keeps settling while the gripper acts.
    servo: bool,
    /// Kinesthetic replay: the velocity the spline passes the last waypoint with.
    waypoint_velocity: Vec<f64>,
    servo_tau: f64,
}

impl Played {
    fn emit(&mut self, dt: f64, segment: usize, label: usize) {
        let t = self.samples.len() as f64 * dt;
        self.samples
            .push((t, self.q.clone(), self.v.clone(), segment, label));
    }
}

impl Motion {
    /// The true motion of the whole plan, from `start` (resting there first when `park`).
    pub(super) fn play(
        &self,
        plan: &[Move],
        start: &[f64],
        park: bool,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<Sample> {
        let mut played = Played {
            q: start.to_vec(),
            v: vec![0.0; self.dof],
            samples: Vec::new(),
            servo: false,
            waypoint_velocity: vec![0.0; self.dof],
            servo_tau: rng.gen_range(0.03..0.12),
        };
        // The park rest, which belongs to the first move.
        if park {
            let rest = rng.gen_range(0.5..1.5);
            let n = (rest / self.dt).round() as usize;
            for _ in 0..n {
                played.emit(self.dt, 0, plan.first().map_or(0, |m| m.label));
            }
        }
        for (segment, m) in plan.iter().enumerate() {
            self.play_move(&mut played, segment, m, plan.get(segment + 1), rng);
        }
        played.samples
    }

    fn play_move(
        &self,
        played: &mut Played,
        segment: usize,
        m: &Move,
        next_move: Option<&Move>,
        rng: &mut Xoshiro256PlusPlus,
    ) {
        let (arm, dof, dt) = (self.arm, self.dof, self.dt);
        let gripper_move = m.label == self.gripper_labels.0 || m.label == self.gripper_labels.1;
        if !gripper_move {
            played.servo = m.profile == Profile::Lag;
        }
        let from = played.q.clone();
        let via = via_point(&from, &m.target, arm, rng);
        let accel_share = rng.gen_range(0.15..0.4);
        let teleop =
            (matches!(m.profile, Profile::Teleop | Profile::Mouse) && !gripper_move).then(|| {
                Teleop::draw(
                    rng,
                    &from,
                    &m.target,
                    arm,
                    m.duration,
                    m.profile == Profile::Mouse,
                )
            });
        // The spline's velocity at this move's waypoint: along the Catmull-Rom tangent
        // (towards the next waypoint), slowed to the drawn share, zero where it pauses.
        let start_velocity = std::mem::replace(&mut played.waypoint_velocity, vec![0.0; dof]);
        if m.profile == Profile::Kinesthetic && m.rest == 0.0 {
            if let Some(next) = next_move {
                played.waypoint_velocity = (0..dof)
                    .map(|j| {
                        m.shape_parameter * (next.target[j] - from[j])
                            / (m.duration + next.duration)
                    })
                    .collect();
            }
        }
        // A person finishes a move's corrections before setting off again.
        let total = teleop
            .as_ref()
            .map_or(m.duration, |op| op.end().max(m.duration))
            + m.rest;
        let n = (total / dt).round().max(1.0) as usize;
        for k in 0..n {
            let t = (k + 1) as f64 * dt;
            let r = match &teleop {
                Some(op) => op.at(&from, t),
                None if m.profile == Profile::Proportional && !gripper_move => from
                    .iter()
                    .zip(&m.target)
                    .map(|(a, g)| g + (a - g) * (-m.shape_parameter * t).exp())
                    .collect(),
                None if m.profile == Profile::Kinesthetic && !gripper_move => hermite(
                    &from,
                    &start_velocity,
                    &m.target,
                    &played.waypoint_velocity,
                    m.duration,
                    t,
                ),
                None => reference(
                    m.profile,
                    &from,
                    &m.target,
                    &via,
                    accel_share,
                    m.duration,
                    t,
                ),
            };
            let next = self.servo_step(played, m, gripper_move, &r);
            played.v = next
                .iter()
                .zip(&played.q)
                .map(|(a, b)| (a - b) / dt)
                .collect();
            played.q = next;
            played.emit(dt, segment, m.label);
        }
    }

    /// The joints after one sample period towards the reference `r`. A lagging servo
    /// follows its reference with a first-order lag (sub-stepped); while the gripper acts,
    /// the arm's servo keeps settling onto its goal.
    fn servo_step(&self, played: &Played, m: &Move, gripper_move: bool, r: &[f64]) -> Vec<f64> {
        let mut next = played.q.clone();
        for j in 0..self.dof {
            let lagging =
                m.profile == Profile::Lag || (gripper_move && played.servo && j < self.arm);
            let reference = if gripper_move && j < self.arm {
                m.target[j]
            } else {
                r[j]
            };
            if lagging {
                for _ in 0..4 {
                    next[j] += (reference - next[j]) * (self.dt / 4.0) / played.servo_tau;
                }
            } else {
                next[j] = r[j];
            }
        }
        next
    }
}

/// The via point: off the straight line by 30-60% of the move's length, in the arm's
/// joints only.
pub(super) fn via_point(
    from: &[f64],
    target: &[f64],
    arm: usize,
    rng: &mut Xoshiro256PlusPlus,
) -> Vec<f64> {
    let dist = super::super::joint_distance(from, target);
    let dir: Vec<f64> = (0..from.len()).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-9);
    let off = rng.gen_range(0.3..0.6) * dist;
    from.iter()
        .zip(target)
        .zip(&dir)
        .enumerate()
        .map(|(j, ((a, b), d))| {
            let mid = 0.5 * (a + b);
            if j < arm {
                mid + off * d / norm
            } else {
                mid
            }
        })
        .collect()
}

/// One move of the plan: to `target`, then a rest; one controller of the ground truth.
pub(super) struct Move {
    pub(super) target: Vec<f64>,
    pub(super) label: usize,
    pub(super) profile: Profile,
    pub(super) duration: f64,
    pub(super) rest: f64,
    /// Proportional: the gain k (1/s). Kinesthetic: the speed at the waypoint as a
    /// share of the move's mean speed (unless it pauses there).
    pub(super) shape_parameter: f64,
}

/// One true sample: time, positions, velocities, segment and goal label.
pub(super) type Sample = (f64, Vec<f64>, Vec<f64>, usize, usize);
