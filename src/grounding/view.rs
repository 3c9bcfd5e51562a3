//! Where the arm stands so that the camera sees the table: a look pose derived from the
//! robot model and the camera, for reading goals the arm hides at home.
//!
//! The table the arm works on is the part of the table plane that the camera sees and the
//! arm can reach (within its length of its shoulder). The arm hides a point of it when
//! the camera's line of sight to the point passes within the arm's thickness of one of
//! its links (segments between consecutive link origins, the arm's skeleton). The look
//! pose is the reachable posture, above the table, that hides the least of it, and of
//! those the nearest to home (a short move); it is found by a seeded search, so the same
//! robot and camera give the same pose.

use crate::robot::{CameraModel, RobotModel};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// How thick the arm is taken to be about its skeleton, metres: a little over the
/// half-width of a PR2, UR5 or Panda forearm, so a pose that clears the table by this
/// margin clears it for the real links.
pub const LINK_RADIUS_M: f64 = 0.05;
/// A look pose is worth the move when the arm at home hides this much more of the table.
pub const HIDDEN_WORTH_A_LOOK: f64 = 0.01;
/// Pixels between the sight lines that sample the table.
const GRID_PX: usize = 4;
/// Postures tried: drawn over the joint ranges, then refined about the best.
const DRAWS: usize = 400;
const REFINEMENTS: usize = 300;
/// Hidden shares within this of the least count as equal; the nearer to home wins.
const HIDDEN_TIE: f64 = 0.002;

/// The sampled points of the table the arm works on, and the camera's eye.
pub struct TableView {
    eye: Vector3<f64>,
    points: Vec<Vector3<f64>>,
}

impl TableView {
    /// The points of the plane at height `z` seen through a grid of the image's pixels
    /// and within the arm's reach.
    pub fn of(robot: &RobotModel, cam: &CameraModel, z: f64, home: &[f64]) -> TableView {
        let skeleton = robot.chain.link_origins(home);
        let shoulder = skeleton.first().copied().unwrap_or_else(Vector3::zeros);
        let reach: f64 = skeleton.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
        let mut points = Vec::new();
        for v in (GRID_PX / 2..cam.height as usize).step_by(GRID_PX) {
            for u in (GRID_PX / 2..cam.width as usize).step_by(GRID_PX) {
                if let Some(p) = cam.pixel_on_plane(u as f64 + 0.5, v as f64 + 0.5, z) {
                    if (p - shoulder).norm() <= reach {
                        points.push(p);
                    }
                }
            }
        }
        TableView {
            eye: cam.optical_in_base.translation.vector,
            points,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The share of the table's points the arm at `q` hides from the camera.
    pub fn hidden_share(&self, robot: &RobotModel, q: &[f64]) -> f64 {
        if self.points.is_empty() {
            return 0.0;
        }
        let links = robot.chain.link_origins(q);
        let hidden = self
            .points
            .iter()
            .filter(|&&p| {
                links
                    .windows(2)
                    .any(|l| blocks_sight(self.eye, p, l[0], l[1], LINK_RADIUS_M))
            })
            .count();
        hidden as f64 / self.points.len() as f64
    }
}

/// Whether the arm at `q` comes within `margin` of the camera's line of sight from `eye`
/// to `p`: an object at `p` may be partly hidden, so a reading of it is not clear.
pub fn arm_near_sight(
    robot: &RobotModel,
    q: &[f64],
    eye: Vector3<f64>,
    p: Vector3<f64>,
    margin: f64,
) -> bool {
    robot
        .chain
        .link_origins(q)
        .windows(2)
        .any(|l| blocks_sight(eye, p, l[0], l[1], margin))
}

/// Whether the link from `a` to `b`, `radius` thick, crosses the sight line from `eye` to
/// `p` before it reaches `p`.
fn blocks_sight(
    eye: Vector3<f64>,
    p: Vector3<f64>,
    a: Vector3<f64>,
    b: Vector3<f64>,
    radius: f64,
) -> bool {
    let (s, t) = closest_params(eye, p, a, b);
    let on_sight = eye + (p - eye) * s;
    let on_link = a + (b - a) * t;
    // Where the link only touches the point itself, it stands beside it, not in front.
    (on_sight - on_link).norm() < radius && (p - on_sight).norm() > radius
}

/// Parameters (s on p0..p1, t on q0..q1, each in 0..1) of the closest points of two
/// segments.
fn closest_params(
    p0: Vector3<f64>,
    p1: Vector3<f64>,
    q0: Vector3<f64>,
    q1: Vector3<f64>,
) -> (f64, f64) {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    if a <= 1e-12 && e <= 1e-12 {
        return (0.0, 0.0);
    }
    if a <= 1e-12 {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    if e <= 1e-12 {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    let mut s = if denom > 1e-12 {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// A posture from which the camera sees the table the arm works on.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct LookPose {
    pub q: Vec<f64>,
    /// The share of the table the arm hides there, and at home.
    pub hidden: f64,
    pub hidden_at_home: f64,
}

/// The look pose of a robot under a camera over a table at height `z`, searched from
/// `home`.
pub fn look_pose(robot: &RobotModel, cam: &CameraModel, z: f64, home: &[f64]) -> LookPose {
    let view = TableView::of(robot, cam, z, home);
    let hidden_at_home = view.hidden_share(robot, home);
    let above = |q: &[f64]| {
        robot
            .chain
            .link_origins(q)
            .iter()
            .skip(1)
            .all(|p| p.z > z + 2.0 * LINK_RADIUS_M)
    };
    let ranges: Vec<(f64, f64)> = robot
        .chain
        .joints
        .iter()
        .map(|j| {
            j.limits
                .unwrap_or((-std::f64::consts::PI, std::f64::consts::PI))
        })
        .collect();
    let from_home = |q: &[f64]| -> f64 {
        q.iter()
            .zip(home)
            .zip(&ranges)
            .map(|((a, b), (lo, hi))| ((a - b) / (hi - lo).max(1e-9)).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let better = |a: (f64, f64), b: (f64, f64)| {
        a.0 < b.0 - HIDDEN_TIE || (a.0 <= b.0 + HIDDEN_TIE && a.1 < b.1)
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x100c_1d0e);
    let mut best = home.to_vec();
    let mut best_score = (hidden_at_home, 0.0);
    for _ in 0..DRAWS {
        let q: Vec<f64> = ranges
            .iter()
            .map(|&(lo, hi)| rng.gen_range(lo..=hi))
            .collect();
        if !above(&q) {
            continue;
        }
        let score = (view.hidden_share(robot, &q), from_home(&q));
        if better(score, best_score) {
            (best, best_score) = (q, score);
        }
    }
    // Refine: small moves about the best, fewer hidden points or as few and nearer home.
    for i in 0..REFINEMENTS {
        let step = 0.25 * (1.0 - i as f64 / REFINEMENTS as f64) + 0.02;
        let mut q = best.clone();
        for (x, &(lo, hi)) in q.iter_mut().zip(&ranges) {
            *x = (*x + rng.gen_range(-step..=step) * (hi - lo)).clamp(lo, hi);
        }
        if !above(&q) {
            continue;
        }
        let score = (view.hidden_share(robot, &q), from_home(&q));
        if better(score, best_score) {
            (best, best_score) = (q, score);
        }
    }
    LookPose {
        q: best,
        hidden: best_score.0,
        hidden_at_home,
    }
}
