//! Robot model: a serial chain picked out of a URDF, its forward kinematics, and the
//! pinhole camera that looks at it.

pub mod arms;
mod camera;
mod chain;
pub mod select;

pub use camera::{convex_hull, inside_convex, CameraModel, Projection};
pub use chain::{Chain, ChainJoint, JointKind};

use anyhow::{bail, Context, Result};
use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::path::Path;

/// The PR2 right-arm chain, used when a URDF has both links and no `--chain` is given.
pub const DEFAULT_BASE: &str = "base_link";
pub const DEFAULT_TIP: &str = "r_gripper_tool_frame";

/// The PR2 torso + right arm description bundled with Funnel.
pub const PR2_ARM_URDF: &str = include_str!("../../fixtures/pr2_arm.urdf");

/// Which part of a URDF to model: `base:tip`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChainSpec {
    pub base: String,
    pub tip: String,
}

impl std::str::FromStr for ChainSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.split_once(':') {
            Some((b, t)) if !b.is_empty() && !t.is_empty() => Ok(ChainSpec {
                base: b.to_string(),
                tip: t.to_string(),
            }),
            _ => Err(format!("expected BASE_LINK:TIP_LINK, got '{s}'")),
        }
    }
}

/// A robot description reduced to what Funnel models: one serial chain.
#[derive(Debug, Clone)]
pub struct RobotModel {
    pub name: String,
    pub chain: Chain,
    /// A gripper's actuated joints below the chain's end (see [`chain::end_joints`]):
    /// modelled beside the chain when a log lists them and they move.
    pub end_joints: Vec<ChainJoint>,
    /// Every joint name in the URDF (movable or not), to tell modelled joints from others.
    pub all_joints: Vec<String>,
    /// No description was had: the joints are modelled as angles alone, and forward
    /// kinematics (camera overlays, attribution, grounding, execution) is not available.
    pub joint_space: bool,
    /// A two-armed robot modelled as both arms' joints: each arm's own chain from its
    /// description, left then right, which an arm explained on its own takes (empty when
    /// there is no description or one chain is modelled).
    pub arms: Vec<RobotModel>,
}

impl RobotModel {
    pub fn from_urdf_file(path: &Path, spec: Option<&ChainSpec>) -> Result<Self> {
        let text = read_urdf_file(path)?;
        Self::from_urdf_str(&text, spec).with_context(|| format!("in URDF file {}", path.display()))
    }

    pub fn from_urdf_str(text: &str, spec: Option<&ChainSpec>) -> Result<Self> {
        Ok(Self::for_joints(text, spec, &HashSet::new())?.0)
    }

    /// The model of a description for a log whose messages name `named` joints: the
    /// given chain, else the one [`select::auto_chain`] finds. Also says how the chain was
    /// chosen. The text is bounded before it is parsed.
    pub fn for_joints(
        text: &str,
        spec: Option<&ChainSpec>,
        named: &HashSet<String>,
    ) -> Result<(Self, String)> {
        Self::for_joints_moving(text, spec, named, &HashSet::new())
    }

    /// [`Self::for_joints`], where of chains that name as many joints the one whose joints
    /// move wins (`still`: joints the log lists but never moves).
    pub fn for_joints_moving(
        text: &str,
        spec: Option<&ChainSpec>,
        named: &HashSet<String>,
        still: &HashSet<String>,
    ) -> Result<(Self, String)> {
        select::check_urdf_text(text)?;
        let robot = urdf_rs::read_from_string(text)
            .map_err(|e| anyhow::anyhow!("URDF does not parse: {e}"))?;
        let (spec, why) = match spec {
            Some(s) => (s.clone(), format!("chain {} -> {} as given", s.base, s.tip)),
            None => select::auto_chain_moving(&robot, named, still)?,
        };
        Ok((Self::from_urdf(&robot, Some(&spec))?, why))
    }

    pub fn bundled_pr2_arm() -> Self {
        Self::from_urdf_str(PR2_ARM_URDF, None).expect("bundled PR2 arm URDF is valid")
    }

    /// One of the bundled robots by short name (`pr2`, `ur5`, `panda`, `z1`).
    pub fn bundled(short: &str) -> Result<Self> {
        let b = select::bundled(short).ok_or_else(|| {
            anyhow::anyhow!(
                "no bundled robot '{short}' (bundled: {})",
                select::BUNDLED_SHORT.join(", ")
            )
        })?;
        Self::from_urdf_str(b.text, None).with_context(|| format!("bundled {}", b.file))
    }

    pub fn from_urdf(robot: &urdf_rs::Robot, spec: Option<&ChainSpec>) -> Result<Self> {
        let links: BTreeSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
        let spec = match spec {
            Some(s) => s.clone(),
            None => select::auto_chain(robot, &HashSet::new())?.0,
        };
        for link in [&spec.base, &spec.tip] {
            if !links.contains(link.as_str()) {
                bail!(
                    "link '{link}' named in the chain is not in the URDF (it has {} links; \
                     root link: {}; leaf links: {})",
                    links.len(),
                    root_link(robot).unwrap_or("?"),
                    leaf_links(robot).join(", ")
                );
            }
        }
        let chain = Chain::from_urdf(robot, &spec.base, &spec.tip)?;
        let end_joints = chain::end_joints(robot, &chain)?;
        Ok(RobotModel {
            name: robot.name.clone(),
            chain,
            end_joints,
            all_joints: robot.joints.iter().map(|j| j.name.clone()).collect(),
            joint_space: false,
            arms: Vec::new(),
        })
    }

    /// A model of joint angles alone, for a log of a robot with no description: `arm`
    /// joints as a chain (revolute, unlimited, every frame at the base, so forward
    /// kinematics says nothing) and `end` joints (a gripper's) beside it.
    pub fn joint_space(arm: &[String], end: &[String]) -> Self {
        let joint = |name: &String| ChainJoint {
            name: name.clone(),
            kind: JointKind::Revolute,
            origin: nalgebra::Isometry3::identity(),
            axis: nalgebra::Vector3::z_axis(),
            limits: None,
            child_link: format!("{name}_link"),
        };
        let joints: Vec<ChainJoint> = arm.iter().map(joint).collect();
        let mut links = vec![(
            "joint_space_base".to_string(),
            None,
            nalgebra::Isometry3::identity(),
        )];
        links.extend(joints.iter().enumerate().map(|(i, j)| {
            (
                j.child_link.clone(),
                Some(i),
                nalgebra::Isometry3::identity(),
            )
        }));
        RobotModel {
            name: "joint space (no robot description)".into(),
            chain: Chain {
                base: "joint_space_base".into(),
                tip: joints
                    .last()
                    .map_or("joint_space_base".into(), |j| j.child_link.clone()),
                joints,
                tip_offset: nalgebra::Isometry3::identity(),
                links,
            },
            end_joints: end.iter().map(joint).collect(),
            all_joints: arm.iter().chain(end).cloned().collect(),
            joint_space: true,
            arms: Vec::new(),
        }
    }

    /// The chains of a description's two arms, when the log names two arms that both move
    /// (`names`, `still`) and each arm's joints are one chain of the description: the
    /// chain that names most of that arm's joints, all of whose joints that arm lists.
    /// Left then right, with how each was chosen; None where either arm has no such chain.
    fn arm_chains(
        text: &str,
        names: &[String],
        still: &HashSet<String>,
    ) -> Option<Vec<(RobotModel, String)>> {
        let moving: Vec<bool> = names.iter().map(|n| !still.contains(n)).collect();
        let arms = arms::two_arms(names, &moving, Self::is_gripper_name)?;
        arms.iter()
            .map(|arm| {
                let side: HashSet<String> = arm.all().iter().map(|&i| names[i].clone()).collect();
                let (model, why) = Self::for_joints_moving(text, None, &side, still).ok()?;
                let chain = model.joint_names();
                let own = chain.len() >= 2 && chain.iter().all(|j| side.contains(j));
                own.then(|| (model, format!("the {} arm: {why}", arm.side.name())))
            })
            .collect()
    }

    /// Both arms of a two-armed description as the log names them: their joints in joint
    /// space, each arm's own chain kept for it ([`Self::arms`]); with what was chosen, for
    /// the notes. None where [`Self::arm_chains`] finds no chain for an arm.
    pub fn of_two_arms(
        text: &str,
        names: &[String],
        still: &HashSet<String>,
    ) -> Option<(Self, String)> {
        let arms = Self::arm_chains(text, names, still)?;
        let why = format!(
            "each arm's own chain ({}); the two arms stepped together are joint angles alone, each arm explained on its own has its chain's kinematics",
            arms.iter().map(|(_, why)| why.as_str()).collect::<Vec<_>>().join("; ")
        );
        let (end, arm): (Vec<String>, Vec<String>) = names
            .iter()
            .cloned()
            .partition(|n| Self::is_gripper_name(n));
        let mut robot = Self::joint_space(&arm, &end);
        robot.arms = arms.into_iter().map(|(m, _)| m).collect();
        Some((robot, why))
    }

    /// Whether a joint's name says it belongs to a gripper or hand, for a model with no
    /// description to tell (see [`select::is_end_effector_joint`]).
    pub fn is_gripper_name(name: &str) -> bool {
        select::is_gripper_word(name)
    }

    /// Put `prefix` before every joint name, as a log that namespaces its joints names them.
    pub fn prefix_joints(&mut self, prefix: &str) {
        for j in self
            .chain
            .joints
            .iter_mut()
            .chain(self.end_joints.iter_mut())
        {
            j.name = format!("{prefix}{}", j.name);
        }
        for n in self.all_joints.iter_mut() {
            *n = format!("{prefix}{n}");
        }
    }

    pub fn joint_names(&self) -> Vec<String> {
        self.chain.joints.iter().map(|j| j.name.clone()).collect()
    }

    pub fn dof(&self) -> usize {
        self.chain.joints.len()
    }
}

/// A URDF file's text, refused before reading when it is larger than any description.
pub fn read_urdf_file(path: &Path) -> Result<String> {
    let len = std::fs::metadata(path)
        .with_context(|| format!("cannot read URDF file {}", path.display()))?
        .len();
    if len > select::MAX_URDF_BYTES as u64 {
        bail!(
            "URDF file {} is {len} bytes; at most {} are read",
            path.display(),
            select::MAX_URDF_BYTES
        );
    }
    std::fs::read_to_string(path)
        .with_context(|| format!("cannot read URDF file {}", path.display()))
}

fn root_link(robot: &urdf_rs::Robot) -> Option<&str> {
    let children: BTreeSet<&str> = robot.joints.iter().map(|j| j.child.link.as_str()).collect();
    robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .find(|l| !children.contains(l))
}

/// Links that are no joint's parent: the natural chain tips.
fn leaf_links(robot: &urdf_rs::Robot) -> Vec<String> {
    let parents: BTreeMap<&str, ()> = robot
        .joints
        .iter()
        .map(|j| (j.parent.link.as_str(), ()))
        .collect();
    robot
        .links
        .iter()
        .filter(|l| !parents.contains_key(l.name.as_str()))
        .map(|l| l.name.clone())
        .collect()
}
