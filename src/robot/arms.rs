//! Two-armed robots: which of a log's joints belong to the left arm, which to the right,
//! and which to neither (a torso, a head). Read off the names as drivers and datasets
//! spell them: `left_`/`right_` (ALOHA, Baxter, two SO-101 arms), `l_`/`r_` (Reachy 2,
//! PR2), `arm_left_1_joint` (TIAGo++), `leftArm`, `Left.Shoulder`.

/// The side a joint's name puts it on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "left" => Some(Side::Left),
            "right" => Some(Side::Right),
            _ => None,
        }
    }
}

/// The side a joint name puts its joint on: a word `left`/`right` anywhere in it (split at
/// `_`, `.`, `/`, `-` and lower-to-upper case changes), or a first word `l`/`r`.
pub fn side_of(name: &str) -> Option<Side> {
    let words = words(name);
    let found = |w: &str| words.iter().any(|x| x == w);
    match (found("left"), found("right")) {
        (true, false) => return Some(Side::Left),
        (false, true) => return Some(Side::Right),
        (true, true) => return None,
        _ => {}
    }
    match words.first().map(String::as_str) {
        Some("l") => Some(Side::Left),
        Some("r") => Some(Side::Right),
        _ => None,
    }
}

fn words(name: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut cur = String::new();
    let mut prev_lower = false;
    for c in name.chars() {
        let split = matches!(c, '_' | '.' | '/' | '-' | ' ') || (c.is_uppercase() && prev_lower);
        if split && !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
        if c.is_alphanumeric() {
            cur.extend(c.to_lowercase());
        }
        prev_lower = c.is_lowercase();
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// One arm of a two-armed robot: the indices (into the names given) of its arm joints
/// and of its gripper's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Arm {
    pub side: Side,
    pub joints: Vec<usize>,
    pub grippers: Vec<usize>,
}

impl Arm {
    /// Its arm joints, then its gripper joints.
    pub fn all(&self) -> Vec<usize> {
        self.joints.iter().chain(&self.grippers).copied().collect()
    }
}

/// The two arms the names describe, left then right, when each side has at least two arm
/// joints that move (`moving[i]` for name `i`); joints of neither side are in neither arm.
/// None for a robot with one arm (the other side's arm listed but still is not an arm
/// here: a one-armed demonstration on a two-armed robot reads as before).
pub fn two_arms(
    names: &[String],
    moving: &[bool],
    is_gripper: impl Fn(&str) -> bool,
) -> Option<[Arm; 2]> {
    let arm = |side: Side| {
        let (grippers, joints): (Vec<usize>, Vec<usize>) = (0..names.len())
            .filter(|&i| side_of(&names[i]) == Some(side))
            .partition(|&i| is_gripper(&names[i]));
        Arm {
            side,
            joints,
            grippers,
        }
    };
    let (left, right) = (arm(Side::Left), arm(Side::Right));
    let moves = |a: &Arm| a.joints.iter().filter(|&&i| moving[i]).count() >= 2;
    (moves(&left) && moves(&right)).then_some([left, right])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sides_as_drivers_and_datasets_name_them() {
        for (name, side) in [
            ("left_waist", Some(Side::Left)),
            ("right_gripper", Some(Side::Right)),
            ("l_shoulder_pitch", Some(Side::Left)),
            ("r_elbow_yaw", Some(Side::Right)),
            ("arm_left_1_joint", Some(Side::Left)),
            ("gripper_right_finger_joint", Some(Side::Right)),
            ("leftArmShoulder", Some(Side::Left)),
            ("Right.Shoulder", Some(Side::Right)),
            ("r_shoulder_pan_joint", Some(Side::Right)),
            ("torso_lift_joint", None),
            ("neck_yaw", None),
            ("shoulder_pan", None),
            ("wrist_roll", None),
            // Words that only contain the letters.
            ("lift", None),
            ("roll", None),
        ] {
            assert_eq!(side_of(name), side, "{name}");
        }
    }

    #[test]
    fn two_arms_only_when_both_move() {
        let names: Vec<String> = [
            "l_shoulder",
            "l_elbow",
            "l_gripper",
            "r_shoulder",
            "r_elbow",
            "r_gripper",
            "neck_yaw",
        ]
        .map(String::from)
        .to_vec();
        let grip = |n: &str| n.contains("gripper");
        let arms = two_arms(&names, &[true; 7], grip).unwrap();
        assert_eq!(arms[0].joints, vec![0, 1]);
        assert_eq!(arms[0].grippers, vec![2]);
        assert_eq!(arms[1].all(), vec![3, 4, 5]);
        // The left arm listed but still: one arm, as before.
        let moving = [false, false, false, true, true, true, true];
        assert!(two_arms(&names, &moving, grip).is_none());
        // A PR2 log of the right arm and the torso.
        let pr2: Vec<String> = [
            "torso_lift_joint",
            "r_shoulder_pan_joint",
            "r_elbow_flex_joint",
        ]
        .map(String::from)
        .to_vec();
        assert!(two_arms(&pr2, &[true; 3], grip).is_none());
    }
}
