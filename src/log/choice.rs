//! Which robot model explains a demonstration: a URDF or bundled robot the user named,
//! else the log's own description, else the bundled robot whose arm the joints name,
//! else joint space. Shared by every format.

use crate::mend::{LoadOption, Mend};
use crate::robot::{ChainSpec, RobotModel};
use anyhow::{bail, Context, Result};
use std::borrow::Cow;

/// A description the user named: a URDF file (load option `urdf`) or a bundled robot
/// (load option `robot`), read once.
pub struct GivenRobot {
    /// How notes name it: the file's path, or the bundled robot and its file.
    pub name: String,
    /// How errors name it: "URDF file PATH" or "the bundled ur5".
    pub context: String,
    pub text: Cow<'static, str>,
}

/// The description `opts` names, if any: its URDF file, else its bundled robot.
pub fn given_robot(opts: &super::LoadOptions) -> Result<Option<GivenRobot>> {
    match (&opts.urdf, &opts.robot) {
        (Some(_), Some(short)) => Err(Mend::load(
            &[LoadOption::Urdf, LoadOption::Robot],
            format!("both a URDF file (load option `urdf`) and the bundled robot '{short}' (load option `robot`) are given; give one"),
        )
        .into()),
        (Some(path), None) => Ok(Some(GivenRobot {
            name: path.display().to_string(),
            context: format!("URDF file {}", path.display()),
            text: Cow::Owned(crate::robot::read_urdf_file(path)?),
        })),
        (None, Some(short)) => {
            let b = crate::robot::select::bundled(short).ok_or_else(|| {
                Mend::load(
                    &[LoadOption::Robot],
                    format!(
                        "no bundled robot '{short}' (load option `robot`; bundled: {})",
                        crate::robot::select::BUNDLED_SHORT.join(", ")
                    ),
                )
            })?;
            Ok(Some(GivenRobot {
                name: format!("the bundled {short} ({}), as given", b.file),
                context: format!("the bundled {short}"),
                text: Cow::Borrowed(b.text),
            }))
        }
        (None, None) => Ok(None),
    }
}

/// What a run without a robot description can and cannot do.
pub const JOINT_SPACE_NOTE: &str = "robot model: none (the log has no robot_description and its joints are not a bundled robot's): \
     the demonstration is explained in joint space; camera overlays, the attribution prior, grounding and execution \
     need forward kinematics: give the robot's URDF (load option `urdf`)";

/// A log with no description whose joints are two arms that both move (and no chain
/// given): both are modelled, in joint space, rather than one bundled arm whose names
/// match one side. Says what it found.
pub(crate) fn two_armed(
    names: &[String],
    still: &std::collections::HashSet<String>,
    chain: Option<&ChainSpec>,
) -> Option<String> {
    if chain.is_some() {
        return None;
    }
    let moving: Vec<bool> = names.iter().map(|n| !still.contains(n)).collect();
    let arms = crate::robot::arms::two_arms(names, &moving, RobotModel::is_gripper_name)?;
    let list = |a: &crate::robot::arms::Arm| {
        a.all()
            .iter()
            .map(|&i| names[i].as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    Some(format!(
        "two arms whose joints move: left ({}) and right ({}); both are modelled, each arm's controllers on its own \
         (no bundled robot's single arm is taken for one side; to model one chain, give load option `chain`)",
        list(&arms[0]),
        list(&arms[1])
    ))
}

/// The robot model for a log: a URDF file the user gave, else the log's own description,
/// else the bundled robot whose arm the messages name; the chain from `chain`, else from
/// the joint names. Says in `notes` where the model came from and how the chain was chosen.
pub fn choose_robot(
    given: Option<&GivenRobot>,
    description: Option<&str>,
    description_topic: Option<&str>,
    chain: Option<&ChainSpec>,
    names: &[String],
    still: &std::collections::HashSet<String>,
    notes: &mut Vec<String>,
) -> Result<RobotModel> {
    let named: std::collections::HashSet<String> = names.iter().cloned().collect();
    let named = &named;
    // Two arms that both move, and a description with a chain for each: both are
    // modelled, each arm explained on its own with its own chain's kinematics.
    if let Some(note) = two_armed(names, still, chain) {
        let (text, from) = match (given, description) {
            (Some(g), _) => (Some(&*g.text), g.name.clone()),
            (None, Some(text)) => (
                Some(text),
                format!(
                    "the log's {} topic",
                    description_topic.unwrap_or("robot_description")
                ),
            ),
            (None, None) => (None, String::new()),
        };
        if let Some((robot, why)) = text.and_then(|t| RobotModel::of_two_arms(t, names, still)) {
            notes.push(note);
            notes.push(format!("robot model from {from}: {why}"));
            return Ok(robot);
        }
    }
    let (robot, why) = if let Some(g) = given {
        let (robot, why) = RobotModel::for_joints_moving(&g.text, chain, named, still)
            .with_context(|| format!("in {}", g.context))?;
        notes.push(format!("robot model from {}", g.name));
        (robot, why)
    } else if let Some(text) = description {
        let topic = description_topic.unwrap_or("robot_description");
        let (robot, why) = RobotModel::for_joints_moving(text, chain, named, still).with_context(|| {
            format!("in the URDF on {topic} (to use another description, give a URDF: load option `urdf`; to pick the chain, load option `chain`)")
        })?;
        notes.push(format!("robot model from the log's {topic} topic"));
        (robot, why)
    } else if let Some(note) = two_armed(names, still, chain) {
        notes.push(note);
        notes.push(JOINT_SPACE_NOTE.to_string());
        let (end, arm): (Vec<String>, Vec<String>) = names
            .iter()
            .cloned()
            .partition(|n| RobotModel::is_gripper_name(n));
        return Ok(RobotModel::joint_space(&arm, &end));
    } else {
        match crate::robot::select::match_bundled_moving(named, chain, still) {
            Ok((robot, bundled, why)) => {
                notes.push(format!(
                    "robot model: bundled {} ({}), whose arm joints the messages name; the log has no robot_description \
                     (for another model of this arm, give a URDF: load option `urdf`)",
                    bundled.name, bundled.file
                ));
                (robot, why)
            }
            Err(_) if chain.is_none() => {
                let (end, arm): (Vec<String>, Vec<String>) = names
                    .iter()
                    .cloned()
                    .partition(|n| RobotModel::is_gripper_name(n));
                notes.push(JOINT_SPACE_NOTE.to_string());
                return Ok(RobotModel::joint_space(&arm, &end));
            }
            Err(e) => return Err(e),
        }
    };
    notes.push(format!("{why}: {}", robot.joint_names().join(", ")));
    Ok(robot)
}

/// The joint-space model of a robot with no description, over the joints `named` (their
/// travel in `spans`): those `chosen`, else every joint that moves, a gripper's (by its
/// name) beside the others. Shared by logs and datasets.
pub(crate) fn joint_space_of(
    named: &[String],
    spans: &[f64],
    chosen: Option<&[String]>,
    source: &str,
    notes: &mut Vec<String>,
) -> Result<RobotModel> {
    let keep: Vec<String> = match chosen {
        Some(list) => {
            if let Some(bad) = list.iter().find(|n| !named.contains(n)) {
                return Err(Mend::load(&[LoadOption::Joints], format!("joint '{bad}' (load option `joints`) is not named on {source} (it names {})",
                    named.join(", "))).into());
            }
            list.to_vec()
        }
        None => {
            let moving: Vec<String> = named
                .iter()
                .zip(spans)
                .filter(|(_, s)| **s > 1e-6)
                .map(|(n, _)| n.clone())
                .collect();
            let still = named.len() - moving.len();
            if moving.is_empty() {
                bail!("no joint on {source} moves ({} listed)", named.len());
            }
            if still > 0 {
                notes.push(format!(
                    "{still} joint(s) on {source} never move and are not modelled (choose joints with load option `joints`)"
                ));
            }
            moving
        }
    };
    let (end, arm): (Vec<String>, Vec<String>) = keep
        .iter()
        .cloned()
        .partition(|n| RobotModel::is_gripper_name(n));
    if arm.is_empty() {
        bail!(
            "every joint chosen on {source} is a gripper's ({}): nothing to model as an arm",
            end.join(", ")
        );
    }
    notes.push(format!(
        "joints modelled in joint space: {}",
        arm.join(", ")
    ));
    Ok(RobotModel::joint_space(&arm, &end))
}
