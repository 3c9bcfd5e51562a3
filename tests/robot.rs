use funnel::robot::{CameraModel, ChainSpec, Projection, RobotModel};
use nalgebra::{Point3, Vector3};

#[test]
fn tool_frame_at_zero_joints_matches_the_pr2_fact() {
    let robot = RobotModel::bundled_pr2_arm();
    assert_eq!(robot.dof(), 8);
    assert_eq!(robot.joint_names()[0], "torso_lift_joint");
    assert_eq!(robot.joint_names()[7], "r_wrist_roll_joint");
    let p = robot.chain.tool_position(&[0.0; 8]);
    assert!(
        (p - Vector3::new(0.951, -0.188, 0.739675)).norm() < 1e-9,
        "{p}"
    );
}

#[test]
fn joints_move_the_tool_the_right_way() {
    let robot = RobotModel::bundled_pr2_arm();
    let mut q = [0.0; 8];
    q[0] = 0.2; // torso lifts along z
    let p = robot.chain.tool_position(&q);
    assert!((p - Vector3::new(0.951, -0.188, 0.939675)).norm() < 1e-9);
    let mut q = [0.0; 8];
    q[1] = std::f64::consts::FRAC_PI_2; // shoulder pan swings the arm to +y
    let p = robot.chain.tool_position(&q);
    assert!(
        (p - Vector3::new(-0.05, -0.188 + 1.001, 0.739675)).norm() < 1e-9,
        "{p}"
    );
    let mut q = [0.0; 8];
    q[4] = -std::f64::consts::FRAC_PI_2; // elbow flex (y axis) lifts the forearm
    let p = robot.chain.tool_position(&q);
    assert!(
        (p - Vector3::new(0.45, -0.188, 0.739675 + 0.501)).norm() < 1e-9,
        "{p}"
    );
}

#[test]
fn link_poses_run_from_base_to_tool() {
    let robot = RobotModel::bundled_pr2_arm();
    let q = [0.1, -0.3, 0.2, 0.4, -0.8, 0.5, -0.6, 0.7];
    let poses = robot.chain.link_poses(&q);
    assert_eq!(poses.first().unwrap().0, "base_link");
    assert_eq!(poses.last().unwrap().0, "r_gripper_tool_frame");
    let tip = poses.last().unwrap().1.translation.vector;
    assert!((tip - robot.chain.tool_position(&q)).norm() < 1e-12);
    assert_eq!(poses.len(), 13); // base_link and the child of each of the 12 joints
}

#[test]
fn a_urdf_without_the_default_chain_gets_its_longest_chain_or_the_one_asked_for() {
    let urdf = r#"<robot name="two"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="j2" type="continuous"><parent link="b"/><child link="c"/><origin xyz="1 0 0"/></joint>
    </robot>"#;
    // Without names to go by, the longest chain of movable joints: a -> c.
    let robot = RobotModel::from_urdf_str(urdf, None).unwrap();
    assert_eq!(
        (robot.chain.base.as_str(), robot.chain.tip.as_str()),
        ("a", "c")
    );
    let spec: ChainSpec = "a:c".parse().unwrap();
    let robot = RobotModel::from_urdf_str(urdf, Some(&spec)).unwrap();
    assert_eq!(robot.joint_names(), vec!["j1", "j2"]);
    assert_eq!(
        robot.chain.joints[1].limits, None,
        "continuous joints are not clamped"
    );
    let p = robot
        .chain
        .tool_position(&[std::f64::consts::FRAC_PI_2, 0.0]);
    assert!((p - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    let bad: Result<ChainSpec, _> = "nocolon".parse();
    assert!(bad.is_err());
    let err = RobotModel::from_urdf_str(urdf, Some(&"a:zzz".parse().unwrap()))
        .unwrap_err()
        .to_string();
    assert!(err.contains("zzz"), "{err}");
}

#[test]
fn projection_follows_the_ros_optical_convention() {
    let pose = CameraModel::look_at(Point3::new(0.0, 0.0, 1.0), Point3::new(1.0, 0.0, 1.0));
    let cam = CameraModel::ideal(640, 480, 500.0, pose);
    // Straight ahead: the principal point.
    match cam.project(&Vector3::new(2.0, 0.0, 1.0)) {
        Projection::Visible { u, v } => {
            assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9)
        }
        p => panic!("{p:?}"),
    }
    // To the robot's right (-y) is image right (+u); up (+z) is image up (-v).
    let p = cam.project(&Vector3::new(2.0, -0.2, 1.1)).pixel().unwrap();
    assert!(
        (p.0 - (320.0 + 500.0 * 0.1)).abs() < 1e-9 && (p.1 - (240.0 - 500.0 * 0.05)).abs() < 1e-9,
        "{p:?}"
    );
    // Behind the camera is never divided through.
    assert_eq!(
        cam.project(&Vector3::new(-1.0, 0.0, 1.0)),
        Projection::Behind
    );
    assert!(matches!(
        cam.project(&Vector3::new(1.0, 5.0, 1.0)),
        Projection::OutOfFrame { .. }
    ));
}
