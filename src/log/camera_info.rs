//! A camera's calibration from the YAML file ROS writes (`camera_calibration_parsers`,
//! what `cameracalibrator` saves and `camera_info_url` points at): `image_width`,
//! `image_height`, `camera_name`, and `camera_matrix` / `projection_matrix` as
//! `{rows, cols, data: [...]}`. Formats that keep no calibration (LeRobot) take their
//! camera from it and a pose given on the command line. Only this layout is read: a
//! small file, its size bounded, every value checked.

use super::ros;
use anyhow::{anyhow, bail, Context, Result};
use std::path::Path;

const MAX_BYTES: u64 = 1 << 20;

/// The calibration in `path`, as the CameraInfo message it describes.
pub fn read(path: &Path) -> Result<ros::CameraInfo> {
    let name = path.display();
    let len = std::fs::metadata(path)
        .with_context(|| format!("cannot read camera calibration {name}"))?
        .len();
    if len > MAX_BYTES {
        bail!("camera calibration {name} is {len} bytes; at most {MAX_BYTES} are read");
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read camera calibration {name}"))?;
    parse(&text).with_context(|| {
        format!("camera calibration {name} (a ROS camera_info YAML: image_width, image_height, camera_matrix, projection_matrix)")
    })
}

/// Top-level `key: value` lines, and each matrix's `data: [...]` (which may run over
/// several lines), by their top-level key.
fn parse(text: &str) -> Result<ros::CameraInfo> {
    let mut scalars: Vec<(String, String)> = Vec::new();
    let mut matrices: Vec<(String, Vec<f64>)> = Vec::new();
    let mut section = String::new();
    let mut lines = text.lines().enumerate();
    while let Some((n, raw)) = lines.next() {
        let line = raw.split('#').next().unwrap_or("");
        if line.trim().is_empty() {
            continue;
        }
        let indented = line.starts_with(' ') || line.starts_with('\t');
        let (key, value) = line
            .trim()
            .split_once(':')
            .ok_or_else(|| anyhow!("line {}: expected KEY: VALUE, got '{}'", n + 1, raw.trim()))?;
        let (key, value) = (key.trim(), value.trim());
        if !indented {
            section = key.to_string();
            if !value.is_empty() {
                scalars.push((key.to_string(), value.to_string()));
            }
            continue;
        }
        if key == "data" {
            let mut list = value.to_string();
            while !list.contains(']') {
                let (_, more) = lines
                    .next()
                    .ok_or_else(|| anyhow!("{section}: data has no closing ']'"))?;
                list.push_str(more);
            }
            let inner = list
                .trim()
                .strip_prefix('[')
                .and_then(|l| l.split(']').next())
                .ok_or_else(|| anyhow!("{section}: data is not a [list]"))?;
            let values = inner
                .split(',')
                .map(str::trim)
                .filter(|v| !v.is_empty())
                .map(|v| {
                    v.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| anyhow!("{section}: '{v}' is not a finite number"))
                })
                .collect::<Result<Vec<_>>>()?;
            matrices.push((section.clone(), values));
        }
    }
    let scalar = |k: &str| {
        scalars
            .iter()
            .find(|(s, _)| s == k)
            .map(|(_, v)| v.as_str())
    };
    let size = |k: &str| -> Result<u32> {
        let v = scalar(k).ok_or_else(|| anyhow!("no {k}"))?;
        v.parse::<u32>()
            .ok()
            .filter(|&x| (1..=65536).contains(&x))
            .ok_or_else(|| anyhow!("{k} is '{v}', expected a size in pixels"))
    };
    let matrix = |k: &str, len: usize| -> Result<Option<Vec<f64>>> {
        match matrices.iter().find(|(s, _)| s == k) {
            None => Ok(None),
            Some((_, v)) if v.len() == len => Ok(Some(v.clone())),
            Some((_, v)) => bail!("{k} has {} values, expected {len}", v.len()),
        }
    };
    let k = matrix("camera_matrix", 9)?.ok_or_else(|| anyhow!("no camera_matrix"))?;
    let p = matrix("projection_matrix", 12)?.unwrap_or_else(|| vec![0.0; 12]);
    let r = matrix("rectification_matrix", 9)?
        .unwrap_or_else(|| vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let d = matrices
        .iter()
        .find(|(s, _)| s == "distortion_coefficients")
        .map(|(_, v)| v.clone())
        .unwrap_or_default();
    let mut info = ros::CameraInfo {
        width: size("image_width")?,
        height: size("image_height")?,
        distortion_model: scalar("distortion_model").unwrap_or("").to_string(),
        d,
        ..Default::default()
    };
    info.k.copy_from_slice(&k);
    info.r.copy_from_slice(&r);
    info.p.copy_from_slice(&p);
    info.header.frame_id = scalar("camera_name").unwrap_or("camera").to_string();
    Ok(info)
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "image_width: 160
image_height: 120
camera_name: camera_optical_frame
camera_matrix:
  rows: 3
  cols: 3
  data: [152, 0, 80,
         0, 152, 60, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0, 0, 0, 0, 0]
projection_matrix:
  rows: 3
  cols: 4
  data: [152, 0, 80, 0, 0, 152, 60, 0, 0, 0, 1, 0]
";

    #[test]
    fn reads_what_ros_writes() {
        let ci = parse(YAML).unwrap();
        assert_eq!((ci.width, ci.height), (160, 120));
        assert_eq!(ci.k[0], 152.0);
        assert_eq!(ci.k[5], 60.0);
        assert_eq!(ci.p[6], 60.0);
        assert_eq!(ci.header.frame_id, "camera_optical_frame");
        assert_eq!(ci.d.len(), 5);
    }

    #[test]
    fn names_what_is_wrong() {
        let e = parse(&YAML.replace("image_width: 160", "image_width: wide")).unwrap_err();
        assert!(format!("{e:#}").contains("image_width"), "{e:#}");
        let e = parse(&YAML.replace("152, 0, 80,\n", "152, 0,\n")).unwrap_err();
        assert!(
            format!("{e:#}").contains("camera_matrix has 8 values"),
            "{e:#}"
        );
        let e = parse(&YAML.replace("[152, 0, 80,\n", "[152, 0, 80,")).unwrap();
        assert_eq!(e.k[1], 0.0);
        let e = parse("image_width: 10\nimage_height: 10\n").unwrap_err();
        assert!(format!("{e:#}").contains("no camera_matrix"), "{e:#}");
    }
}
