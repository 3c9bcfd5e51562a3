//! A small software rasteriser: the table, the objects and the arm, seen by the scene's
//! camera. Flat colours keep the images compressible and the saliency meaningful.

use super::Scene;
use crate::robot::{convex_hull, inside_convex, Projection, RobotModel};
use nalgebra::Vector3;

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn fill_convex(&mut self, pts: &[(f64, f64)], rgb: [u8; 3]) {
        let hull = convex_hull(pts);
        if hull.len() < 3 {
            return;
        }
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in &hull {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let xs = x0.floor().max(0.0) as usize;
        let xe = (x1.ceil().max(0.0) as usize).min(self.w);
        let ys = y0.floor().max(0.0) as usize;
        let ye = (y1.ceil().max(0.0) as usize).min(self.h);
        for y in ys..ye {
            for x in xs..xe {
                if inside_convex(&hull, (x as f64 + 0.5, y as f64 + 0.5)) {
                    self.set(x, y, rgb);
                }
            }
        }
    }

    fn disc(&mut self, c: (f64, f64), r: f64, rgb: [u8; 3]) {
        let xs = (c.0 - r).floor().max(0.0) as usize;
        let xe = ((c.0 + r).ceil().max(0.0) as usize).min(self.w);
        let ys = (c.1 - r).floor().max(0.0) as usize;
        let ye = ((c.1 + r).ceil().max(0.0) as usize).min(self.h);
        for y in ys..ye {
            for x in xs..xe {
                let (dx, dy) = (x as f64 + 0.5 - c.0, y as f64 + 0.5 - c.1);
                if dx * dx + dy * dy <= r * r {
                    self.set(x, y, rgb);
                }
            }
        }
    }

    fn thick_line(&mut self, a: (f64, f64), b: (f64, f64), r: f64, rgb: [u8; 3]) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let steps = (len / (r * 0.5).max(0.5)).ceil().max(1.0) as usize;
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            self.disc((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)), r, rgb);
        }
    }

    fn set(&mut self, x: usize, y: usize, rgb: [u8; 3]) {
        let i = (y * self.w + x) * 3;
        self.px[i..i + 3].copy_from_slice(&rgb);
    }
}

/// Render the scene with the arm at joint angles `q`; rgb8, row-major.
pub fn render_scene(robot: &RobotModel, scene: &Scene, q: &[f64]) -> Vec<u8> {
    let cam = &scene.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut c = Canvas {
        w,
        h,
        px: vec![0; w * h * 3],
    };
    // Floor with a vertical gradient so that position in the image is not featureless.
    for y in 0..h {
        let shade = 70 + (40 * y / h.max(1)) as u8;
        for x in 0..w {
            c.set(x, y, [shade, shade, shade + 8]);
        }
    }
    let project_all = |pts: &[Vector3<f64>]| -> Vec<(f64, f64)> {
        pts.iter()
            .filter_map(|p| match cam.project(p) {
                Projection::Visible { u, v } | Projection::OutOfFrame { u, v } => Some((u, v)),
                Projection::Behind => None,
            })
            .collect()
    };
    let z = scene.table_height;
    let table = [
        Vector3::new(0.35, -0.95, z),
        Vector3::new(1.05, -0.95, z),
        Vector3::new(1.05, 0.45, z),
        Vector3::new(0.35, 0.45, z),
    ];
    c.fill_convex(&project_all(&table), [150, 110, 70]);

    // Far objects first so that near ones cover them.
    let eye = cam.optical_in_base.translation.vector;
    let mut order: Vec<usize> = (0..scene.objects.len()).collect();
    let dist = |i: usize| (Vector3::from(scene.objects[i].position) - eye).norm();
    order.sort_by(|&a, &b| dist(b).total_cmp(&dist(a)));
    for i in order {
        let o = &scene.objects[i];
        let centre = Vector3::from(o.position);
        let s = o.size / 2.0;
        if o.round {
            // A body and a head: two discs.
            if let Some(pc) = cam.project(&centre).pixel() {
                let r = o.size / 2.0 * cam.p[(0, 0)] / (centre - eye).norm();
                c.disc(pc, r, o.rgb);
                let head = centre + Vector3::new(0.0, 0.025, 0.035);
                if let Some(ph) = cam.project(&head).pixel() {
                    c.disc(ph, r * 0.6, o.rgb);
                    c.disc((ph.0 + r * 0.5, ph.1), r * 0.25, [230, 120, 0]);
                }
            }
        } else {
            let corners: Vec<Vector3<f64>> = (0..8)
                .map(|k| {
                    centre
                        + Vector3::new(
                            if k & 1 == 0 { -s } else { s },
                            if k & 2 == 0 { -s } else { s },
                            if k & 4 == 0 { -s } else { s },
                        )
                })
                .collect();
            c.fill_convex(&project_all(&corners), o.rgb);
        }
    }

    // The arm: a grey segment between consecutive distinct link origins.
    let pts = robot.chain.link_origins(q);
    for pair in pts.windows(2) {
        let (a, b) = (cam.project(&pair[0]), cam.project(&pair[1]));
        if let (Some(pa), Some(pb)) = (uv(a), uv(b)) {
            let depth = ((pair[0] + pair[1]) / 2.0 - eye).norm();
            let r = (0.035 * cam.p[(0, 0)] / depth).max(1.0);
            c.thick_line(pa, pb, r, [215, 215, 220]);
        }
    }
    if let Some(tip) = pts.last().and_then(|t| uv(cam.project(t))) {
        c.disc(tip, 2.0, [20, 20, 20]);
    }
    // A gripper joint after the chain's: two fingers, apart by its angle.
    if let Some(&angle) = q.get(robot.dof()) {
        let tool = robot.chain.forward(q);
        let half = 0.008 + 0.04 * (angle / 0.548).clamp(0.0, 1.0);
        for side in [-1.0, 1.0] {
            let a = tool * nalgebra::Point3::new(-0.07, side * half, 0.0);
            let b = tool * nalgebra::Point3::new(0.01, side * half, 0.0);
            if let (Some(pa), Some(pb)) = (uv(cam.project(&a.coords)), uv(cam.project(&b.coords))) {
                let r = (0.012 * cam.p[(0, 0)] / (a.coords - eye).norm()).max(0.8);
                c.thick_line(pa, pb, r, [60, 60, 70]);
            }
        }
    }
    if scene.brightness != 1.0 {
        for p in c.px.iter_mut() {
            *p = (*p as f64 * scene.brightness).round().clamp(0.0, 255.0) as u8;
        }
    }
    c.px
}

fn uv(p: Projection) -> Option<(f64, f64)> {
    match p {
        Projection::Visible { u, v } | Projection::OutOfFrame { u, v } => Some((u, v)),
        Projection::Behind => None,
    }
}
