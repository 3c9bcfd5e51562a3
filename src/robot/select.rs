//! Choosing what to model from a robot description a log (or a user) hands us: the text
//! is bounded before it is parsed, and the arm's chain is found from the joint names the
//! log publishes rather than from one robot's link names.

use super::{ChainSpec, RobotModel, DEFAULT_BASE, DEFAULT_TIP};
use crate::mend::{LoadOption, Mend};
use anyhow::{bail, Result};
use std::collections::{BTreeSet, HashMap, HashSet};

/// Largest robot description read (the full public PR2 is 133 KB).
pub const MAX_URDF_BYTES: usize = 8 << 20;
/// Deepest element nesting accepted (a URDF nests five or six levels).
pub const MAX_URDF_DEPTH: usize = 64;
/// Most elements accepted (the full PR2 has about 2,600).
pub const MAX_URDF_ELEMENTS: usize = 200_000;

/// Refuse a description that is too large, too deep or too busy to parse safely: the XML
/// parser recurses per level and slows with nesting, and the text may come from a log.
pub fn check_urdf_text(text: &str) -> Result<()> {
    if text.len() > MAX_URDF_BYTES {
        bail!(
            "the robot description is {} bytes; at most {MAX_URDF_BYTES} are read",
            text.len()
        );
    }
    let b = text.as_bytes();
    let (mut depth, mut elements, mut i) = (0usize, 0usize, 0usize);
    let find = |from: usize, pat: &[u8]| -> Option<usize> {
        b[from..]
            .windows(pat.len())
            .position(|w| w == pat)
            .map(|p| from + p)
    };
    while i < b.len() {
        if b[i] != b'<' {
            i += 1;
            continue;
        }
        let rest = &b[i..];
        let skip_to = |pat: &[u8], what: &str| -> Result<usize> {
            find(i, pat)
                .map(|p| p + pat.len())
                .ok_or_else(|| anyhow::anyhow!("the robot description has an unterminated {what}"))
        };
        if rest.starts_with(b"<!--") {
            i = skip_to(b"-->", "comment")?;
        } else if rest.starts_with(b"<![CDATA[") {
            i = skip_to(b"]]>", "CDATA section")?;
        } else if rest.starts_with(b"<?") {
            i = skip_to(b"?>", "processing instruction")?;
        } else if rest.starts_with(b"<!") {
            // Entity definitions could expand without bound: a URDF needs none.
            let end = skip_to(b">", "declaration")?;
            if b[i..end].contains(&b'[') {
                bail!("the robot description declares a DOCTYPE with an internal subset (entities); URDFs have none");
            }
            i = end;
        } else if rest.starts_with(b"</") {
            depth = depth.saturating_sub(1);
            i = skip_to(b">", "closing tag")?;
        } else {
            // An element: find its end outside quoted attribute values.
            let mut j = i + 1;
            let mut quote: Option<u8> = None;
            while j < b.len() {
                match (quote, b[j]) {
                    (None, b'"' | b'\'') => quote = Some(b[j]),
                    (Some(q), c) if c == q => quote = None,
                    (None, b'>') => break,
                    _ => {}
                }
                j += 1;
            }
            if j >= b.len() {
                bail!("the robot description ends inside a tag");
            }
            elements += 1;
            if elements > MAX_URDF_ELEMENTS {
                bail!("the robot description has more than {MAX_URDF_ELEMENTS} elements");
            }
            if b[j - 1] != b'/' {
                depth += 1;
                if depth > MAX_URDF_DEPTH {
                    bail!("the robot description nests elements more than {MAX_URDF_DEPTH} deep");
                }
            }
            i = j + 1;
        }
    }
    Ok(())
}

/// A joint that belongs to a gripper or hand rather than the arm: it mimics another, is
/// mimicked, or is named (or moves a link named) for fingers, grippers, jaws or claws.
pub fn is_end_effector_joint(robot: &urdf_rs::Robot, j: &urdf_rs::Joint) -> bool {
    let named = is_gripper_word;
    j.mimic.is_some()
        || robot
            .joints
            .iter()
            .any(|o| o.mimic.as_ref().is_some_and(|m| m.joint == j.name))
        || named(&j.name)
        // A joint that moves a link named for the gripper is the gripper's, unless that
        // link carries the gripper's own joint: then it is the wrist that turns the
        // gripper (the SO-100's wrist_roll moves `gripper_link`, which carries `gripper`).
        || (named(&j.child.link) && !carries_gripper_joint(robot, &j.child.link))
}

/// Whether a movable joint named for a gripper hangs below `link` (through fixed joints).
fn carries_gripper_joint(robot: &urdf_rs::Robot, link: &str) -> bool {
    let mut links = vec![(link, 0usize)];
    while let Some((l, depth)) = links.pop() {
        for j in robot.joints.iter().filter(|j| j.parent.link == l) {
            if is_movable(j) && is_gripper_word(&j.name) {
                return true;
            }
            if j.joint_type == urdf_rs::JointType::Fixed && depth < 64 {
                links.push((j.child.link.as_str(), depth + 1));
            }
        }
    }
    false
}

/// A name of a finger, gripper, jaw or claw.
pub fn is_gripper_word(s: &str) -> bool {
    const WORDS: [&str; 4] = ["finger", "gripper", "jaw", "claw"];
    let s = s.to_ascii_lowercase();
    WORDS.iter().any(|w| s.contains(w))
}

fn is_movable(j: &urdf_rs::Joint) -> bool {
    matches!(
        j.joint_type,
        urdf_rs::JointType::Revolute
            | urdf_rs::JointType::Continuous
            | urdf_rs::JointType::Prismatic
    )
}

/// How well a link's name says "this is the tool point": a TCP beats a tool frame beats
/// an end-effector link beats anything else.
fn tip_score(link: &str) -> u8 {
    let l = link.to_ascii_lowercase();
    if l.contains("tcp") {
        3
    } else if l.contains("tool") {
        2
    } else if l.contains("ee") || l.contains("end_effector") || l.contains("flange") {
        1
    } else {
        0
    }
}

/// The chain to model, chosen from the joints the log names: the serial chain with the
/// most named arm joints (gripper joints excluded), from the link that carries its first
/// named joint to the best tool link fixed below its last (a TCP, tool0, an
/// end-effector link, else the last arm link). Returns the chain and a sentence saying
/// how it was chosen.
pub fn auto_chain(robot: &urdf_rs::Robot, names: &HashSet<String>) -> Result<(ChainSpec, String)> {
    auto_chain_moving(robot, names, &HashSet::new())
}

/// [`auto_chain`], where of chains that name as many joints the one with the most joints
/// that move wins (`still`: the joints the log lists but never moves, as the idle arm of
/// a two-armed robot).
pub fn auto_chain_moving(
    robot: &urdf_rs::Robot,
    names: &HashSet<String>,
    still: &HashSet<String>,
) -> Result<(ChainSpec, String)> {
    // Without names (no log yet), every joint counts.
    let named = |j: &str| names.is_empty() || names.contains(j);
    let links: BTreeSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    let by_parent: HashMap<&str, Vec<&urdf_rs::Joint>> =
        robot.joints.iter().fold(HashMap::new(), |mut m, j| {
            m.entry(j.parent.link.as_str())
                .or_insert_with(Vec::new)
                .push(j);
            m
        });
    let children: HashSet<&str> = robot.joints.iter().map(|j| j.child.link.as_str()).collect();
    // The PR2 right arm keeps its historical chain when the log names its joints.
    if links.contains(DEFAULT_BASE) && links.contains(DEFAULT_TIP) {
        let spec = ChainSpec {
            base: DEFAULT_BASE.into(),
            tip: DEFAULT_TIP.into(),
        };
        if let Ok(chain) = super::Chain::from_urdf(robot, &spec.base, &spec.tip) {
            if chain.joints.iter().all(|j| named(&j.name)) {
                return Ok((
                    spec,
                    format!("chain {DEFAULT_BASE} -> {DEFAULT_TIP} (the PR2 right arm)"),
                ));
            }
        }
    }
    // Walk the tree from every root without recursion, counting named arm joints.
    struct Best<'a> {
        count: usize,
        moving: usize,
        path: Vec<&'a urdf_rs::Joint>,
    }
    let mut best: Option<Best> = None;
    let mut ties: Vec<&str> = Vec::new();
    let mut stack: Vec<(&str, Vec<&urdf_rs::Joint>, usize, usize)> = robot
        .links
        .iter()
        .filter(|l| !children.contains(l.name.as_str()))
        .map(|l| (l.name.as_str(), Vec::new(), 0, 0))
        .collect();
    let mut visited = 0usize;
    let mut moving_decided = false;
    while let Some((link, path, count, moving)) = stack.pop() {
        visited += 1;
        if visited > robot.links.len() + 1 {
            bail!("the URDF's joint tree has a cycle");
        }
        match &best {
            Some(b) if count < b.count => {}
            Some(b) if count == b.count && count > 0 && moving < b.moving => {
                moving_decided = true;
            }
            Some(b) if count == b.count && count > 0 && moving == b.moving => {
                // Only a tie between different joints matters (not the fixed links below one).
                if path
                    .iter()
                    .filter(|j| is_movable(j))
                    .map(|j| j.name.as_str())
                    .ne(b
                        .path
                        .iter()
                        .filter(|j| is_movable(j))
                        .map(|j| j.name.as_str()))
                {
                    ties.push(link);
                }
            }
            _ => {
                if count > 0 {
                    if best.as_ref().is_some_and(|b| b.count == count) {
                        moving_decided = true;
                    }
                    ties.clear();
                }
                best = Some(Best {
                    count,
                    moving,
                    path: path.clone(),
                });
            }
        }
        for j in by_parent.get(link).into_iter().flatten() {
            let arm = is_movable(j) && !is_end_effector_joint(robot, j);
            if is_movable(j) && !arm {
                continue;
            }
            let mut p = path.clone();
            p.push(j);
            stack.push((
                j.child.link.as_str(),
                p,
                count + usize::from(arm && named(&j.name)),
                moving + usize::from(arm && named(&j.name) && !still.contains(&j.name)),
            ));
        }
    }
    let Some(best) = best.filter(|b| b.count > 0) else {
        let movable: Vec<&str> = robot
            .joints
            .iter()
            .filter(|j| is_movable(j))
            .map(|j| j.name.as_str())
            .collect();
        let mut seen: Vec<&String> = names.iter().collect();
        seen.sort();
        bail!(
            "none of the URDF's {} movable joints is named in the joint messages (URDF joints: {}; messages name: {}); \
             the description may be of another robot",
            movable.len(),
            movable.join(", "),
            seen.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ")
        );
    };
    let arm: Vec<&urdf_rs::Joint> = best
        .path
        .iter()
        .copied()
        .filter(|j| is_movable(j) && named(&j.name))
        .collect();
    let first = arm.first().expect("count > 0");
    let last = arm.last().expect("count > 0");
    let base = first.parent.link.clone();
    let spec = ChainSpec {
        base,
        tip: tool_link(&by_parent, &last.child.link),
    };
    let mut why = format!(
        "chain {} -> {} chosen from the joint names: {} arm joint(s) the messages name",
        spec.base, spec.tip, best.count
    );
    if !ties.is_empty() {
        why.push_str(&format!(
            " (as many as the chain to {}; choose with the load option `chain`)",
            ties[0]
        ));
    } else if moving_decided {
        why.push_str(&format!(
            "; of the chains that name as many, the one whose {} joint(s) move (the others the log lists stay still)",
            best.moving
        ));
    }
    Ok((spec, why))
}

/// The tool link: among the links fixed below the last arm joint's link (`last`), the
/// best named as a tool; `last` itself when none is.
fn tool_link(by_parent: &HashMap<&str, Vec<&urdf_rs::Joint>>, last: &str) -> String {
    let mut tip = (tip_score(last), 0usize, last.to_string());
    let mut fixed: Vec<(&str, usize)> = vec![(last, 0)];
    while let Some((link, depth)) = fixed.pop() {
        for j in by_parent
            .get(link)
            .into_iter()
            .flatten()
            .filter(|j| j.joint_type == urdf_rs::JointType::Fixed)
        {
            let c = j.child.link.as_str();
            let cand = (tip_score(c), depth + 1, c.to_string());
            // Higher score, then nearer the arm (a TCP beats the fingertip pads), then name.
            if cand.0 > tip.0
                || (cand.0 == tip.0 && cand.0 > 0 && (cand.1, &cand.2) < (tip.1, &tip.2))
            {
                tip = cand;
            }
            if depth < 64 {
                fixed.push((c, depth + 1));
            }
        }
    }
    tip.2
}

/// A robot description bundled with Funnel, for logs that carry none.
pub struct Bundled {
    pub name: &'static str,
    pub file: &'static str,
    pub text: &'static str,
}

pub const BUNDLED: [Bundled; 11] = [
    Bundled {
        name: "PR2 torso + right arm",
        file: "fixtures/pr2_arm.urdf",
        text: super::PR2_ARM_URDF,
    },
    Bundled {
        name: "UR5",
        file: "fixtures/robots/ur5.urdf",
        text: include_str!("../../fixtures/robots/ur5.urdf"),
    },
    Bundled {
        name: "Franka Panda",
        file: "fixtures/robots/panda.urdf",
        text: include_str!("../../fixtures/robots/panda.urdf"),
    },
    Bundled {
        name: "Unitree Z1",
        file: "fixtures/robots/z1.urdf",
        text: include_str!("../../fixtures/robots/z1.urdf"),
    },
    Bundled {
        name: "SO-101",
        file: "fixtures/robots/so101.urdf",
        text: include_str!("../../fixtures/robots/so101.urdf"),
    },
    Bundled {
        name: "SO-100",
        file: "fixtures/robots/so100.urdf",
        text: include_str!("../../fixtures/robots/so100.urdf"),
    },
    Bundled {
        name: "xArm 7",
        file: "fixtures/robots/xarm7.urdf",
        text: include_str!("../../fixtures/robots/xarm7.urdf"),
    },
    Bundled {
        name: "Kinova Jaco 2 (j2s6s200)",
        file: "fixtures/robots/kinova_j2s6s200.urdf",
        text: include_str!("../../fixtures/robots/kinova_j2s6s200.urdf"),
    },
    Bundled {
        name: "Baxter",
        file: "fixtures/robots/baxter.urdf",
        text: include_str!("../../fixtures/robots/baxter.urdf"),
    },
    Bundled {
        name: "UR3",
        file: "fixtures/robots/ur3.urdf",
        text: include_str!("../../fixtures/robots/ur3.urdf"),
    },
    Bundled {
        name: "UR10",
        file: "fixtures/robots/ur10.urdf",
        text: include_str!("../../fixtures/robots/ur10.urdf"),
    },
];

/// The short names of [`BUNDLED`], in its order.
pub const BUNDLED_SHORT: [&str; 11] = [
    "pr2", "ur5", "panda", "z1", "so101", "so100", "xarm7", "jaco2", "baxter", "ur3", "ur10",
];

/// A bundled robot by short name ([`BUNDLED_SHORT`]).
pub fn bundled(short: &str) -> Option<&'static Bundled> {
    let i = BUNDLED_SHORT.iter().position(|s| *s == short)?;
    Some(&BUNDLED[i])
}

/// The bundled descriptions, parsed once per process (every log without a description
/// is matched against all of them).
fn parsed_bundled() -> &'static [Option<urdf_rs::Robot>] {
    static PARSED: std::sync::OnceLock<Vec<Option<urdf_rs::Robot>>> = std::sync::OnceLock::new();
    PARSED.get_or_init(|| {
        BUNDLED
            .iter()
            .map(|b| urdf_rs::read_from_string(b.text).ok())
            .collect()
    })
}

/// The bundled robot whose arm the messages name in full (the most joints wins), for a
/// log without a description.
pub fn match_bundled(
    named: &HashSet<String>,
    spec: Option<&ChainSpec>,
) -> Result<(RobotModel, &'static Bundled, String)> {
    match_bundled_moving(named, spec, &HashSet::new())
}

/// [`match_bundled`], choosing among a robot's chains as [`auto_chain_moving`] does.
pub fn match_bundled_moving(
    named: &HashSet<String>,
    spec: Option<&ChainSpec>,
    still: &HashSet<String>,
) -> Result<(RobotModel, &'static Bundled, String)> {
    let mut best: Option<((usize, bool), RobotModel, &'static Bundled, String)> = None;
    let mut ties: Vec<&'static str> = Vec::new();
    for (b, robot) in BUNDLED.iter().zip(parsed_bundled()) {
        let Some(robot) = robot else { continue };
        let joints: Vec<&str> = robot.joints.iter().map(|j| j.name.as_str()).collect();
        // The log may name every joint with one prefix (a namespace, `follower_`).
        let Some(prefix) = shared_prefix(named, &joints) else {
            continue;
        };
        let unprefixed: HashSet<String> = named
            .iter()
            .filter_map(|n| n.strip_prefix(prefix.as_str()))
            .map(str::to_string)
            .collect();
        let chosen = match spec {
            Some(s) => Some((s.clone(), format!("chain {} -> {} as given", s.base, s.tip))),
            None => {
                let still: HashSet<String> = still
                    .iter()
                    .filter_map(|n| n.strip_prefix(prefix.as_str()))
                    .map(str::to_string)
                    .collect();
                auto_chain_moving(robot, &unprefixed, &still).ok()
            }
        };
        let Some((chain, mut why)) = chosen else {
            continue;
        };
        let Ok(mut model) = RobotModel::from_urdf(robot, Some(&chain)) else {
            continue;
        };
        if !model.joint_names().iter().all(|n| unprefixed.contains(n)) {
            continue;
        }
        // Evidence, not one matching name: the log must name most of the arm joints
        // between the robot's root and the chain's tip (an `l_wrist_roll` on a
        // humanoid is not an SO-101 with one joint).
        let above = arm_joints_to(robot, &chain.tip);
        let named_above = above.iter().filter(|j| unprefixed.contains(**j)).count();
        if named_above * 2 < above.len() || (model.dof() < 2 && above.len() >= 2) {
            continue;
        }
        why.push_str(&format!(
            "; weighed: the log names {named_above} of the {} arm joints from its root to {}",
            above.len(),
            chain.tip
        ));
        if !prefix.is_empty() {
            model.prefix_joints(&prefix);
            why.push_str(&format!(" (its joints named with the prefix '{prefix}')"));
        }
        // The most joints wins; of as many, one named as the log names them.
        let rank = (model.dof(), prefix.is_empty());
        match &best {
            Some((r, ..)) if rank < *r => {}
            Some((r, ..)) if rank == *r => ties.push(b.name),
            _ => {
                ties.clear();
                best = Some((rank, model, b, why));
            }
        }
    }
    match best {
        Some((_, model, b, mut why)) => {
            if !ties.is_empty() {
                why.push_str(&format!(
                    "; {} name(s) the same joints, so the first bundled is taken (another: load option `urdf`)",
                    ties.join(", ")
                ));
            }
            Ok((model, b, why))
        }
        None => {
            let mut seen: Vec<&String> = named.iter().collect();
            seen.sort();
            Err(Mend::load(&[LoadOption::Urdf], format!("the log has no robot description (no std_msgs/String on a robot_description topic) and its joints \
                 ({}) are not those of a bundled robot ({}); give the robot's URDF (load option `urdf`)",
                seen.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
                BUNDLED.iter().map(|b| b.name).collect::<Vec<_>>().join(", "))).into())
        }
    }
}

/// The arm joints (movable, not a gripper's) on the way from the description's root to
/// `tip`.
fn arm_joints_to<'a>(robot: &'a urdf_rs::Robot, tip: &str) -> Vec<&'a str> {
    let parent_joint: HashMap<&str, &urdf_rs::Joint> = robot
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j))
        .collect();
    let mut out = Vec::new();
    let mut link = tip;
    // A tree has no more joints on a path than it has joints.
    for _ in 0..=robot.joints.len() {
        let Some(j) = parent_joint.get(link) else {
            break;
        };
        if is_movable(j) && !is_end_effector_joint(robot, j) {
            out.push(j.name.as_str());
        }
        link = j.parent.link.as_str();
    }
    out
}

/// The prefix the log puts before a description's joint names: "" when it names some of
/// them as they are, else the one prefix most of the log's names carry before a joint of
/// the description (`None` when no name ends in one of them).
fn shared_prefix(named: &HashSet<String>, joints: &[&str]) -> Option<String> {
    if joints.iter().any(|j| named.contains(*j)) {
        return Some(String::new());
    }
    let mut counts: HashMap<&str, usize> = HashMap::new();
    for n in named {
        // The longest joint name the log's name ends with, after a separator-like cut.
        if let Some(j) = joints
            .iter()
            .filter(|j| n.len() > j.len() && n.ends_with(**j))
            .max_by_key(|j| j.len())
        {
            *counts.entry(&n[..n.len() - j.len()]).or_default() += 1;
        }
    }
    counts
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(a.0)))
        .map(|(p, _)| p.to_string())
}

/// Everything Funnel does with a description's text, for fuzzing: whatever the bytes,
/// this returns (errors are expected) and never panics.
pub fn exercise(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    let names: HashSet<String> = ["joint1", "shoulder_pan_joint", "torso_lift_joint"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let _ = RobotModel::for_joints(text, None, &names);
    let _ = RobotModel::for_joints(text, None, &HashSet::new());
}
