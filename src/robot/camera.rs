use nalgebra::{Isometry3, Matrix3, Matrix3x4, Point3, Vector3};

/// A pinhole camera as `sensor_msgs/CameraInfo` describes it, placed in the robot's base
/// frame. The optical frame is ROS's: x right, y down, z forward.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    pub width: u32,
    pub height: u32,
    /// Row-major intrinsic matrix of the raw image.
    pub k: Matrix3<f64>,
    /// Row-major projection matrix of the rectified image; projection uses it.
    pub p: Matrix3x4<f64>,
    pub frame_id: String,
    /// Pose of the optical frame in the robot's base frame.
    pub optical_in_base: Isometry3<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Projection {
    /// In front of the camera and inside the image.
    Visible { u: f64, v: f64 },
    /// In front of the camera but outside the image bounds.
    OutOfFrame { u: f64, v: f64 },
    /// At or behind the image plane: never divided through.
    Behind,
}

impl Projection {
    pub fn pixel(&self) -> Option<(f64, f64)> {
        match *self {
            Projection::Visible { u, v } => Some((u, v)),
            _ => None,
        }
    }
}

impl CameraModel {
    /// The camera a calibration describes (`k` and `p` row-major, as CameraInfo keeps
    /// them), placed at `optical_in_base`. An all-zero `p` (some drivers leave it empty)
    /// is taken as `k`; a `p` with no depth row is refused.
    pub fn from_calibration(
        (width, height): (u32, u32),
        k: &[f64; 9],
        p: &[f64; 12],
        frame_id: &str,
        optical_in_base: Isometry3<f64>,
    ) -> Result<Self, String> {
        if width == 0 || height == 0 {
            return Err("the calibration has a zero image size".into());
        }
        let k = Matrix3::from_row_slice(k);
        let mut p = Matrix3x4::from_row_slice(p);
        if p.iter().all(|x| *x == 0.0) {
            p = Matrix3x4::from_columns(&[
                k.column(0).into(),
                k.column(1).into(),
                k.column(2).into(),
                Vector3::zeros(),
            ]);
        }
        if p[(2, 2)] == 0.0 {
            return Err("the projection matrix has no depth row (p[10] is 0)".into());
        }
        Ok(CameraModel {
            width,
            height,
            k,
            p,
            frame_id: frame_id.trim_start_matches('/').to_string(),
            optical_in_base,
        })
    }

    /// A distortion-free camera with focal length `f` pixels and centred principal point.
    pub fn ideal(width: u32, height: u32, f: f64, optical_in_base: Isometry3<f64>) -> Self {
        let (cx, cy) = (width as f64 / 2.0, height as f64 / 2.0);
        let k = Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0);
        let p = Matrix3x4::new(f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0);
        CameraModel {
            width,
            height,
            k,
            p,
            frame_id: "camera_optical_frame".into(),
            optical_in_base,
        }
    }

    /// Place a camera at `eye` looking at `target`, with the image's up roughly +z.
    pub fn look_at(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
        // Optical z forward, y down: build the rotation whose columns are the optical axes.
        let z = (target - eye).normalize();
        let up = Vector3::z();
        let x = z.cross(&up).normalize(); // right
        let y = z.cross(&x); // down
        let rot = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        Isometry3::from_parts(
            nalgebra::Translation3::from(eye.coords),
            nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
        )
    }

    /// The ray through pixel (u, v) (continuous coordinates, as [`Self::project`] gives
    /// them): its origin, the camera's centre, and its unit direction, in the base frame.
    pub fn ray(&self, u: f64, v: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let m = self.p.fixed_view::<3, 3>(0, 0).into_owned();
        let inv = m.try_inverse()?;
        let centre = -(inv * self.p.column(3));
        let dir = inv * Vector3::new(u, v, 1.0);
        let origin = self
            .optical_in_base
            .transform_point(&Point3::from(centre))
            .coords;
        let dir = self
            .optical_in_base
            .transform_vector(&dir)
            .try_normalize(1e-12)?;
        Some((origin, dir))
    }

    /// Where the ray through pixel (u, v) meets the horizontal plane at height `z`, when
    /// it meets it in front of the camera.
    pub fn pixel_on_plane(&self, u: f64, v: f64, z: f64) -> Option<Vector3<f64>> {
        let (o, d) = self.ray(u, v)?;
        if d.z.abs() < 1e-9 {
            return None;
        }
        let t = (z - o.z) / d.z;
        (t > 0.0).then(|| o + d * t)
    }

    /// Project a point given in the robot's base frame.
    pub fn project(&self, point_in_base: &Vector3<f64>) -> Projection {
        let pc = self
            .optical_in_base
            .inverse_transform_point(&Point3::from(*point_in_base));
        let h = self.p * pc.to_homogeneous();
        // Points on or behind the image plane have no meaningful pixel.
        if pc.z <= 1e-9 || h.z <= 1e-12 {
            return Projection::Behind;
        }
        let (u, v) = (h.x / h.z, h.y / h.z);
        if u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64 {
            Projection::Visible { u, v }
        } else {
            Projection::OutOfFrame { u, v }
        }
    }
}

fn cross(o: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
}

/// The convex hull of image points, counter-clockwise in pixel coordinates.
pub fn convex_hull(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = pts.to_vec();
    p.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Whether `p` lies inside (or on) a hull from [`convex_hull`].
pub fn inside_convex(hull: &[(f64, f64)], p: (f64, f64)) -> bool {
    (0..hull.len()).all(|i| cross(hull[i], hull[(i + 1) % hull.len()], p) >= 0.0)
}
