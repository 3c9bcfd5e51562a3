//! One builder from a table of joint samples to a [`Demo`], for every format whose
//! samples arrive as rows of named columns (LeRobot datasets, UR RTDE recordings): the
//! robot model (given, named by the recording, or joint space), the columns it models in
//! its order, and velocities. A new tabular format reads its columns and stamps into a
//! [`JointTable`] and calls [`JointTable::into_demo`].

use super::{velocity, Demo, ImageStore, LoadOptions, VelocitySource};
use crate::robot::RobotModel;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;

/// An episode's joints as a tabular format reads them, before a robot model is chosen.
pub struct JointTable {
    /// The file or dataset the samples come from.
    pub source: PathBuf,
    /// How messages name it ("ROOT episode 3", a file's path).
    pub label: String,
    /// The columns' joint names.
    pub names: Vec<String>,
    /// Seconds from the first sample.
    pub times: Vec<f64>,
    /// Row-major, `names.len()` a row.
    pub positions: Vec<f64>,
    /// The recording's own velocities, in the shape of `positions`, where it has them.
    pub velocities: Option<Vec<f64>>,
    /// The positions are joint angles in radians, which a robot model can explain.
    pub angles: bool,
    /// A bundled robot the recording names, and where it names it ("the dataset's
    /// robot_type").
    pub named_robot: Option<(&'static str, &'static str)>,
    /// Why no robot models angles when none is given or named right ("the robot type
    /// is not a bundled robot's").
    pub unnamed_robot: &'static str,
    /// Load option `units` mends a table whose positions may not be angles.
    pub units_mend: bool,
    /// Ground truth's sidecar file, and whether the user gave it (else it was found
    /// beside the recording).
    pub truth: Option<(PathBuf, bool)>,
    pub episode: Option<usize>,
    pub notes: Vec<String>,
    /// Camera frames on the samples' clock (a dataset's video), and the camera.
    pub images: Option<ImageStore>,
    pub other_cameras: Vec<std::sync::Arc<ImageStore>>,
    pub camera: Option<crate::robot::CameraModel>,
}

impl JointTable {
    /// How messages name what the table came from.
    fn kind(&self) -> &'static str {
        if self.episode.is_some() {
            "dataset"
        } else {
            "recording"
        }
    }

    /// The demonstration: the robot model, the columns it models in its order (chain
    /// joints, then the end joints the table has), velocities from the table or
    /// estimated from the positions on their stamps.
    pub fn into_demo(mut self, opts: &LoadOptions) -> Result<Demo> {
        let width = self.names.len();
        let n = self.times.len();
        if width == 0 || self.positions.len() != n * width {
            bail!(
                "{}: {} positions for {n} rows of {width} joints",
                self.label,
                self.positions.len()
            );
        }
        let mut notes = std::mem::take(&mut self.notes);
        let (robot, order) = match self.robot(opts, &mut notes)? {
            Some(r) => {
                let order = self.columns_of(&r)?;
                (r, order)
            }
            None => self.joint_space_model(opts, &mut notes)?,
        };
        let dof = order.len();
        let joint_names: Vec<String> = order.iter().map(|&j| self.names[j].clone()).collect();
        let pick = |values: &[f64]| -> Vec<f64> {
            (0..n)
                .flat_map(|t| order.iter().map(move |&j| (t, j)))
                .map(|(t, j)| values[t * width + j])
                .collect()
        };
        let positions = pick(&self.positions);
        let given = self
            .velocities
            .as_deref()
            .filter(|v| v.len() == n * width && v.iter().all(|x| x.is_finite()))
            .map(pick);
        let (velocities, velocity_source, velocity_half_window) = match given {
            Some(v) => {
                notes.push("velocities: the recording's own".to_string());
                (v, VelocitySource::Message, 0)
            }
            None => {
                let e = velocity::estimate(&self.times, &positions, dof);
                notes.push(format!(
                    "velocities: {} of positions on their stamps (the {} carries none)",
                    if e.half_window == 1 {
                        "central differences".to_string()
                    } else {
                        format!("local quadratic fits over ±{} samples", e.half_window)
                    },
                    self.kind()
                ));
                (
                    e.velocities,
                    VelocitySource::FiniteDifference,
                    e.half_window,
                )
            }
        };
        let truth = match &self.truth {
            Some((p, given)) => crate::truth::read_sidecar(p, *given, &self.times, &mut notes)?,
            None => None,
        };
        Ok(Demo {
            source: self.source,
            robot,
            joint_names,
            times: self.times,
            start_ns: 0,
            positions,
            velocities,
            velocity_source,
            velocity_half_window,
            images: std::sync::Arc::new(self.images.unwrap_or_else(ImageStore::empty)),
            other_cameras: self.other_cameras,
            camera: self.camera,
            truth,
            scene: None,
            notes,
            topics: Vec::new(),
            episode: self.episode,
        })
    }

    /// The robot: from the URDF or bundled robot given, else the one the recording
    /// names, when the positions are angles; None for joint space.
    fn robot(&self, opts: &LoadOptions, notes: &mut Vec<String>) -> Result<Option<RobotModel>> {
        let given = super::given_robot(opts)?;
        Ok(match (self.named_robot, self.angles, given) {
            (_, true, Some(g)) => {
                // Two arms, each a chain of the description: both modelled, each arm
                // explained on its own with its chain ([`RobotModel::of_two_arms`]).
                let two = opts
                    .chain
                    .is_none()
                    .then(|| RobotModel::of_two_arms(&g.text, &self.names, &Default::default()))
                    .flatten();
                if let Some((r, why)) = two {
                    notes.push(format!("robot model from {}: {why}", g.name));
                    return Ok(Some(r));
                }
                let named: std::collections::HashSet<String> = self.names.iter().cloned().collect();
                let (r, why) = RobotModel::for_joints(&g.text, opts.chain.as_ref(), &named)
                    .with_context(|| format!("in {}", g.context))?;
                notes.push(format!("robot model from {}; {why}", g.name));
                Some(r)
            }
            (Some((short, named_by)), true, None) => {
                let r = RobotModel::bundled(short)?;
                if r.joint_names().iter().all(|j| self.names.contains(j)) {
                    notes.push(format!("robot model: bundled {short}, from {named_by}"));
                    Some(r)
                } else {
                    notes.push(format!(
                        "the bundled {short} does not name the {}'s joints ({}): joint space",
                        self.kind(),
                        self.names.join(", ")
                    ));
                    None
                }
            }
            _ => None,
        })
    }

    /// The table's columns of the robot's joints, then of the end joints it has.
    fn columns_of(&self, r: &RobotModel) -> Result<Vec<usize>> {
        if let Some(missing) = r
            .joint_names()
            .into_iter()
            .find(|j| !self.names.contains(j))
        {
            bail!(
                "{}: the robot model's joint {missing} is not in the {} (it has {})",
                self.source.display(),
                self.kind(),
                self.names.join(", ")
            );
        }
        let mut names = r.joint_names();
        names.extend(
            r.end_joints
                .iter()
                .filter(|e| self.names.contains(&e.name))
                .map(|e| e.name.clone()),
        );
        Ok(names
            .iter()
            .map(|n| self.names.iter().position(|d| d == n).expect("named"))
            .collect())
    }

    /// A joint-space model of the table's joints (spans from its rows), with its columns.
    fn joint_space_model(
        &self,
        opts: &LoadOptions,
        notes: &mut Vec<String>,
    ) -> Result<(RobotModel, Vec<usize>)> {
        let why = if self.angles {
            self.unnamed_robot
        } else {
            "the positions are not known to be angles"
        };
        notes.push(format!(
            "robot model: none ({why}): explained in joint space; camera overlays, the attribution prior, grounding and \
             execution need forward kinematics: {}",
            if self.units_mend {
                "give the units (load option `units`) and, for a robot Funnel does not bundle, its URDF (load option `urdf`)"
            } else {
                "give the robot (load option `robot`) or its URDF (load option `urdf`)"
            }
        ));
        let width = self.names.len();
        let spans: Vec<f64> = (0..width)
            .map(|j| {
                let (lo, hi) = self
                    .positions
                    .iter()
                    .skip(j)
                    .step_by(width)
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &p| {
                        (a.min(p), b.max(p))
                    });
                hi - lo
            })
            .collect();
        if opts.joints.is_none() {
            let still: std::collections::HashSet<String> = self
                .names
                .iter()
                .zip(&spans)
                .filter(|(_, s)| **s <= 1e-6)
                .map(|(n, _)| n.clone())
                .collect();
            notes.extend(super::choice::two_armed(
                &self.names,
                &still,
                opts.chain.as_ref(),
            ));
        }
        let model = super::choice::joint_space_of(
            &self.names,
            &spans,
            opts.joints.as_deref(),
            &self.label,
            notes,
        )?;
        let order: Vec<usize> = model
            .joint_names()
            .iter()
            .chain(model.end_joints.iter().map(|e| &e.name))
            .map(|j| self.names.iter().position(|d| d == j).expect("named"))
            .collect();
        Ok((model, order))
    }
}
