//! A log far above the rate its motion needs, thinned for the filter: every `every`
//! consecutive samples become one, the mean of their times, angles and velocities. The
//! block mean is the anti-aliasing filter (a boxcar, whose first null sits at the thinned
//! rate), so what the thinned stream keeps is the motion, not its sampling noise folded
//! down. Only whole blocks are kept: a log that grows keeps the thinned samples it had.

use super::Demo;
use std::f64::consts::{PI, TAU};

impl Demo {
    /// This demo thinned to one sample in every `every` (see the module). `every` of 1
    /// copies it. Images, camera, notes and topics are shared; ground truth is moved to
    /// the thinned samples.
    pub fn decimated(&self, every: usize) -> Demo {
        let every = every.max(1);
        let d = self.dof();
        let blocks = self.len() / every;
        let continuous = self.continuous_joints();
        let mut times = Vec::with_capacity(blocks);
        let mut positions = Vec::with_capacity(blocks * d);
        let mut velocities = Vec::with_capacity(blocks * d);
        let scale = 1.0 / every as f64;
        for b in 0..blocks {
            let span = b * every..(b + 1) * every;
            times.push(self.times[span.clone()].iter().sum::<f64>() * scale);
            let first = self.position(span.start);
            for j in 0..d {
                // A continuous joint's angles are averaged about the block's first, so a
                // block that crosses ±π does not average to the other side of the circle.
                let mut sum = 0.0;
                for t in span.clone() {
                    let x = self.position(t)[j];
                    sum += if continuous[j] {
                        wrap(x - first[j])
                    } else {
                        x - first[j]
                    };
                }
                positions.push(first[j] + sum * scale);
            }
            for j in 0..d {
                velocities.push(span.clone().map(|t| self.velocity(t)[j]).sum::<f64>() * scale);
            }
        }
        Demo {
            source: self.source.clone(),
            robot: self.robot.clone(),
            joint_names: self.joint_names.clone(),
            times,
            start_ns: self.start_ns,
            positions,
            velocities,
            velocity_source: self.velocity_source,
            // The estimate's reach in thinned samples, rounded up, and one more: a block
            // with a switch inside it mixes the controls either side, as an estimated
            // velocity does (every > 1 here; a copy keeps its window).
            velocity_half_window: if every > 1 {
                self.velocity_half_window.div_ceil(every) + 1
            } else {
                self.velocity_half_window
            },
            images: self.images.clone(),
            other_cameras: self.other_cameras.clone(),
            camera: self.camera.clone(),
            truth: self.truth.as_ref().map(|truth| {
                truth
                    .iter()
                    .filter(|s| s.sample % every == 0 && s.sample / every < blocks)
                    .map(|s| {
                        let mut s = s.clone();
                        s.sample /= every;
                        s
                    })
                    .collect()
            }),
            scene: self.scene.clone(),
            notes: self.notes.clone(),
            topics: self.topics.clone(),
            episode: self.episode,
        }
    }
}

/// An angle difference in (−π, π].
fn wrap(x: f64) -> f64 {
    let y = (x + PI).rem_euclid(TAU) - PI;
    if y == -PI {
        PI
    } else {
        y
    }
}
