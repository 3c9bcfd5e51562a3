//! The scenes a program is executed in: the demonstration's own, rearranged, or under a
//! named condition (objects moved, swapped, one added or taken away), and which object
//! each symbol's goal was at.

use crate::robot::RobotModel;
use crate::sim::{self, Scene};
use anyhow::{Context, Result};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The paper's scene with its objects placed anew: uniformly over the table, at least 12
/// cm apart (seeded). Each object's goal keeps the relation to the object it has in the
/// demo's scene (the tool where the demonstrator held it, relative to the object), solved
/// again by inverse kinematics within the joint limits. (Solving for the nominal hover
/// height instead makes the truth depend on where the arm happens to stall: the demo's
/// goals sit 3 to 6 cm above that height, against a joint limit, and a moved object's
/// anywhere from 2 to 8 cm.)
pub fn rearranged_scene(robot: &RobotModel, seed: u64) -> Scene {
    let mut scene = sim::build_scene(robot, &sim::InspectionOptions::default());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5eed_5ce2e);
    let mut xy: Vec<[f64; 2]> = Vec::new();
    while xy.len() < scene.objects.len() {
        let p = [rng.gen_range(0.52..0.80), rng.gen_range(-0.60..0.20)];
        if xy
            .iter()
            .all(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() >= OBJECT_SPACING_M)
        {
            xy.push(p);
        }
    }
    for (o, p) in scene.objects.iter_mut().zip(&xy) {
        move_object(robot, o, *p);
    }
    scene
}

/// How a test scene differs from the demo's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneCondition {
    /// The objects placed anew ([`rearranged_scene`]).
    Rearranged,
    /// Rearranged, with a copy of one object (same colour and shape) placed as well.
    Distractor,
    /// Rearranged, under light 30% brighter (even seeds) or darker (odd seeds).
    Brightness,
    /// The demo's arrangement with two objects' places exchanged.
    Swapped,
}

impl SceneCondition {
    pub fn name(self) -> &'static str {
        match self {
            SceneCondition::Rearranged => "rearranged",
            SceneCondition::Distractor => "distractor",
            SceneCondition::Brightness => "brightness",
            SceneCondition::Swapped => "swapped",
        }
    }
}

/// A test scene under `condition`, drawn from `seed`.
pub fn scene_under(robot: &RobotModel, condition: SceneCondition, seed: u64) -> Scene {
    match condition {
        SceneCondition::Rearranged => rearranged_scene(robot, seed),
        SceneCondition::Distractor => {
            let mut scene = rearranged_scene(robot, seed);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0xd157_ac7e);
            let like = rng.gen_range(0..scene.objects.len());
            let mut twin = scene.objects[like].clone();
            twin.name = format!("a second {}", twin.name);
            for _ in 0..1000 {
                let p = [rng.gen_range(0.52..0.80), rng.gen_range(-0.60..0.20)];
                if scene.objects.iter().all(|o| {
                    ((p[0] - o.position[0]).powi(2) + (p[1] - o.position[1]).powi(2)).sqrt()
                        >= OBJECT_SPACING_M
                }) {
                    move_object(robot, &mut twin, p);
                    scene.objects.push(twin);
                    break;
                }
            }
            scene
        }
        SceneCondition::Brightness => {
            let mut scene = rearranged_scene(robot, seed);
            scene.brightness = if seed.is_multiple_of(2) { 1.3 } else { 0.7 };
            scene
        }
        SceneCondition::Swapped => {
            let mut scene = sim::build_scene(robot, &sim::InspectionOptions::default());
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5a4b);
            let n = scene.objects.len();
            let a = rng.gen_range(0..n);
            let b = (a + rng.gen_range(1..n)) % n;
            let (pa, pb) = (scene.objects[a].position, scene.objects[b].position);
            move_object(robot, &mut scene.objects[a], [pb[0], pb[1]]);
            move_object(robot, &mut scene.objects[b], [pa[0], pa[1]]);
            scene
        }
    }
}

/// Objects of a test scene are at least this far apart (centre to centre).
pub(super) const OBJECT_SPACING_M: f64 = 0.12;

/// Put an object at (x, y) on the table; its goal keeps the relation to the object it had
/// (the tool where the demonstrator held it, relative to the object), solved again by
/// inverse kinematics within the joint limits.
pub(super) fn move_object(robot: &RobotModel, o: &mut sim::SceneObject, xy: [f64; 2]) {
    let held = robot.chain.tool_position(&o.goal) - Vector3::from(o.position);
    o.position[0] = xy[0];
    o.position[1] = xy[1];
    o.goal = sim::position_ik_within_limits(robot, &(Vector3::from(o.position) + held), &o.goal);
}

/// The object each symbol stands for: the one whose goal in the demo's scene is nearest
/// the symbol's goal.
/// The simulator scene a demo was recorded in (the paper's, or its recorded settings).
pub fn demo_scene(demo: &crate::log::Demo) -> Result<Scene> {
    let Some(scene) = &demo.scene else {
        anyhow::bail!(
            "{} has no /funnel/scene record: execution runs in the simulator's inspection scenes",
            demo.source.display()
        );
    };
    let opts = match scene.get("params") {
        Some(p) => serde_json::from_value(p.clone()).context("the log's scene parameters")?,
        None => crate::sim::InspectionOptions::default(),
    };
    Ok(crate::sim::build_scene(
        &RobotModel::bundled_pr2_arm(),
        &opts,
    ))
}

pub fn symbol_objects(demo_scene: &Scene, goals: &[Vec<f64>]) -> Vec<usize> {
    goals
        .iter()
        .map(|g| {
            (0..demo_scene.objects.len())
                .min_by(|&a, &b| {
                    sim::joint_distance(&demo_scene.objects[a].goal, g)
                        .total_cmp(&sim::joint_distance(&demo_scene.objects[b].goal, g))
                })
                .unwrap_or(0)
        })
        .collect()
}
