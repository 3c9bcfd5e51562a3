use anyhow::{bail, Result};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    Revolute,
    Continuous,
    Prismatic,
}

/// One movable joint of the chain. `origin` already contains every fixed joint between
/// the previous movable joint and this one, so FK does one transform per movable joint.
#[derive(Debug, Clone)]
pub struct ChainJoint {
    pub name: String,
    pub kind: JointKind,
    pub origin: Isometry3<f64>,
    pub axis: Unit<Vector3<f64>>,
    /// `None` for continuous joints (urdf-rs reports them as 0..0).
    pub limits: Option<(f64, f64)>,
    /// The link this joint moves, and the fixed links folded behind it up to the next
    /// movable joint (names and offsets from this joint's frame), for drawing.
    pub child_link: String,
}

/// A movable URDF joint as the chain models it, `origin` already folded.
fn movable(j: &urdf_rs::Joint, kind: JointKind, origin: Isometry3<f64>) -> Result<ChainJoint> {
    let [ax, ay, az] = j.axis.xyz.0;
    let axis = Vector3::new(ax, ay, az);
    if axis.norm() < 1e-12 {
        bail!("joint '{}' has a zero axis", j.name);
    }
    let limits = match kind {
        JointKind::Continuous => None,
        _ if j.limit.lower < j.limit.upper => Some((j.limit.lower, j.limit.upper)),
        _ => None,
    };
    Ok(ChainJoint {
        name: j.name.clone(),
        kind,
        origin,
        axis: Unit::new_normalize(axis),
        limits,
        child_link: j.child.link.clone(),
    })
}

/// Movable joints that hang below the chain's last movable joint without being on the
/// chain and without mimicking another joint: a gripper's actuated joint. They are found
/// on every link fixed below that joint (on the chain to the tip or beside it), and
/// `origin` is in the frame of the chain's last movable joint.
pub fn end_joints(robot: &urdf_rs::Robot, chain: &Chain) -> Result<Vec<ChainJoint>> {
    let last = chain.joints.last().expect("a chain has a movable joint");
    let on_chain: std::collections::HashSet<&str> =
        chain.joints.iter().map(|j| j.name.as_str()).collect();
    let mut out = Vec::new();
    let mut fixed: Vec<(&str, Isometry3<f64>, usize)> =
        vec![(last.child_link.as_str(), Isometry3::identity(), 0)];
    while let Some((link, offset, depth)) = fixed.pop() {
        for j in robot
            .joints
            .iter()
            .filter(|j| j.parent.link == link && !on_chain.contains(j.name.as_str()))
        {
            let kind = match j.joint_type {
                // Fixed links below the last joint hang from its frame too (bounded depth:
                // the tree came from an untrusted description).
                urdf_rs::JointType::Fixed if depth < 64 => {
                    fixed.push((
                        j.child.link.as_str(),
                        offset * pose_of(&j.origin),
                        depth + 1,
                    ));
                    continue;
                }
                _ if j.mimic.is_some() => continue,
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                _ => continue,
            };
            out.push(movable(j, kind, offset * pose_of(&j.origin))?);
        }
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
}

/// A serial chain from `base` to `tip`.
#[derive(Debug, Clone)]
pub struct Chain {
    pub base: String,
    pub tip: String,
    pub joints: Vec<ChainJoint>,
    /// Fixed transform from the last movable joint's frame to the tip link.
    pub tip_offset: Isometry3<f64>,
    /// Every link on the chain with the index of the movable joint whose frame it hangs
    /// from (`None`: the base frame) and its offset in that frame.
    pub links: Vec<(String, Option<usize>, Isometry3<f64>)>,
}

fn pose_of(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, yw] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, yw),
    )
}

impl Chain {
    pub fn from_urdf(robot: &urdf_rs::Robot, base: &str, tip: &str) -> Result<Self> {
        let by_child: HashMap<&str, &urdf_rs::Joint> = robot
            .joints
            .iter()
            .map(|j| (j.child.link.as_str(), j))
            .collect();
        // Walk up from the tip to the base.
        let mut path = Vec::new();
        let mut link = tip;
        while link != base {
            match by_child.get(link) {
                Some(j) => {
                    path.push(*j);
                    link = j.parent.link.as_str();
                }
                None => bail!("link '{tip}' does not descend from '{base}' in this URDF"),
            }
            if path.len() > robot.joints.len() {
                bail!("the URDF joint tree has a cycle above '{tip}'");
            }
        }
        path.reverse();

        let mut joints = Vec::new();
        let mut pending = Isometry3::identity();
        let mut links = vec![(base.to_string(), None, Isometry3::identity())];
        for j in path {
            let origin = pending * pose_of(&j.origin);
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    pending = origin;
                    let frame = if joints.is_empty() {
                        None
                    } else {
                        Some(joints.len() - 1)
                    };
                    links.push((j.child.link.clone(), frame, pending));
                    continue;
                }
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                ref other => bail!(
                    "joint '{}' is of type {other:?}; Funnel models revolute, continuous, \
                     prismatic and fixed joints",
                    j.name
                ),
            };
            joints.push(movable(j, kind, origin)?);
            links.push((
                j.child.link.clone(),
                Some(joints.len() - 1),
                Isometry3::identity(),
            ));
            pending = Isometry3::identity();
        }
        if joints.is_empty() {
            bail!("the chain {base} -> {tip} has no movable joint");
        }
        Ok(Chain {
            base: base.to_string(),
            tip: tip.to_string(),
            joints,
            tip_offset: pending,
            links,
        })
    }

    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    fn joint_motion(j: &ChainJoint, q: f64) -> Isometry3<f64> {
        match j.kind {
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(j.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
            _ => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&j.axis, q),
            ),
        }
    }

    /// Pose of each movable joint's frame (after its motion) in the base frame. A
    /// state may carry end-effector joints after the chain's: they are ignored here.
    pub fn joint_frames(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        assert!(q.len() >= self.joints.len(), "joint vector length");
        let mut t = Isometry3::identity();
        self.joints
            .iter()
            .zip(q)
            .map(|(j, &qi)| {
                t = t * j.origin * Self::joint_motion(j, qi);
                t
            })
            .collect()
    }

    /// Tool (tip link) pose in the base frame.
    pub fn forward(&self, q: &[f64]) -> Isometry3<f64> {
        debug_assert!(q.len() >= self.joints.len());
        let mut t = Isometry3::identity();
        for (j, &qi) in self.joints.iter().zip(q) {
            t = t * j.origin * Self::joint_motion(j, qi);
        }
        t * self.tip_offset
    }

    /// Tool position only; the hot path of projection and IK.
    pub fn tool_position(&self, q: &[f64]) -> Vector3<f64> {
        self.forward(q).translation.vector
    }

    /// The arm's skeleton at `q`: every link origin, base first, consecutive duplicates
    /// (links folded onto one frame) dropped.
    pub fn link_origins(&self, q: &[f64]) -> Vec<Vector3<f64>> {
        let mut pts: Vec<Vector3<f64>> = Vec::new();
        for (_, pose) in self.link_poses(q) {
            let v = pose.translation.vector;
            if pts.last().is_none_or(|l| (l - v).norm() > 1e-6) {
                pts.push(v);
            }
        }
        pts
    }

    /// World pose of every link on the chain, base first, tip last.
    pub fn link_poses(&self, q: &[f64]) -> Vec<(String, Isometry3<f64>)> {
        let frames = self.joint_frames(q);
        self.links
            .iter()
            .map(|(name, frame, offset)| {
                let parent = frame.map(|i| frames[i]).unwrap_or_else(Isometry3::identity);
                (name.clone(), parent * offset)
            })
            .collect()
    }

    /// Clamp a configuration into the joint limits (continuous joints are free).
    pub fn clamp(&self, q: &mut [f64]) {
        for (j, qi) in self.joints.iter().zip(q.iter_mut()) {
            if let Some((lo, hi)) = j.limits {
                *qi = qi.clamp(lo, hi);
            }
        }
    }
}
