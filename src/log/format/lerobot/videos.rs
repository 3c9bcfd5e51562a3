//! An episode's camera frames from the dataset's MP4 videos: where each camera's video is
//! (v3.0: the episode's `videos/KEY/chunk_index`, `file_index`, `from_timestamp` and
//! `to_timestamp` in the episodes table; v2.x: one file per episode by `video_path`),
//! the frames of the episode's stretch put on its clock, and the camera that sees them
//! (LeRobot keeps no calibration: it comes from a ROS camera_info YAML and a pose given
//! on the command line). A video that cannot be read is a note; the joints go on.

use super::meta::{episode_tables, fill, template_values, Dataset, Episode};
use super::parquet::read_columns;
use crate::log::video::VideoStream;
use crate::log::{ImageStore, LoadOptions, Role, FRAME_CACHE_BYTES};
use crate::mend::{LoadOption, Mend};
use crate::robot::CameraModel;
use anyhow::{anyhow, Result};
use polars::prelude::DataType;
use std::path::PathBuf;
use std::sync::Arc;

/// Where one camera's frames of an episode are.
#[derive(Debug, Clone)]
pub struct EpisodeVideo {
    pub camera: String,
    pub file: PathBuf,
    /// The episode's stretch of the file, seconds.
    pub from_s: f64,
    pub to_s: f64,
}

/// Each video camera of episode `ep`, or why its video cannot be found.
pub fn episode_videos(ds: &Dataset, ep: &Episode) -> Vec<Result<EpisodeVideo>> {
    let Some(template) = &ds.video_path else {
        return ds
            .videos
            .iter()
            .map(|c| Err(anyhow!("{c}: info.json gives no video_path")))
            .collect();
    };
    if ds.version.trim_start_matches('v').starts_with('3') {
        return v3_videos(ds, ep, template);
    }
    ds.videos
        .iter()
        .map(|camera| {
            let values = template_values(ep.index, ep.index / ds.chunks_size, ep.index);
            let file = ds
                .root
                .join(fill(&template.replace("{video_key}", camera), &values)?);
            Ok(EpisodeVideo {
                camera: camera.clone(),
                file,
                from_s: 0.0,
                to_s: f64::INFINITY,
            })
        })
        .collect()
}

fn v3_videos(ds: &Dataset, ep: &Episode, template: &str) -> Vec<Result<EpisodeVideo>> {
    let tables = match episode_tables(&ds.root) {
        Ok(t) => t,
        Err(e) => return ds.videos.iter().map(|_| Err(anyhow!("{e:#}"))).collect(),
    };
    ds.videos
        .iter()
        .map(|camera| {
            let names = [
                "chunk_index",
                "file_index",
                "from_timestamp",
                "to_timestamp",
            ]
            .map(|c| format!("videos/{camera}/{c}"));
            let mut columns: Vec<&str> = vec!["episode_index"];
            columns.extend(names.iter().map(String::as_str));
            for table in &tables {
                let df = read_columns(table, &columns)?;
                let number = |name: &str| -> Result<Vec<Option<f64>>> {
                    let c = df
                        .column(name)
                        .and_then(|c| c.cast(&DataType::Float64))
                        .map_err(|e| anyhow!("{}: column {name}: {e}", table.display()))?;
                    Ok(c.f64()
                        .map_err(|e| anyhow!("{}: column {name}: {e}", table.display()))?
                        .iter()
                        .collect())
                };
                let index = number("episode_index")?;
                let Some(row) = index.iter().position(|i| *i == Some(ep.index as f64)) else {
                    continue;
                };
                let at = |name: &str| -> Result<f64> {
                    number(name)?[row]
                        .filter(|v| v.is_finite() && *v >= 0.0)
                        .ok_or_else(|| {
                            anyhow!(
                                "{}: episode {}: {name} is missing or negative",
                                table.display(),
                                ep.index
                            )
                        })
                };
                let (chunk, file) = (at(&names[0])? as usize, at(&names[1])? as usize);
                let (from_s, to_s) = (at(&names[2])?, at(&names[3])?);
                if to_s <= from_s {
                    return Err(anyhow!(
                        "{}: episode {}: {camera}'s video runs from {from_s} s to {to_s} s",
                        table.display(),
                        ep.index
                    ));
                }
                let path = fill(
                    &template.replace("{video_key}", camera),
                    &template_values(ep.index, chunk, file),
                )?;
                return Ok(EpisodeVideo {
                    camera: camera.clone(),
                    file: ds.root.join(path),
                    from_s,
                    to_s,
                });
            }
            Err(anyhow!(
                "episode {} is in no episodes table with {camera}'s video columns",
                ep.index
            ))
        })
        .collect()
}

/// The frames of the episode from the camera chosen (load option `topics`, role `image`,
/// by its feature name; default the first video that opens), on the clock of the joint
/// samples (`first_stamp_s`: the episode's own timestamp of its first row), and the
/// camera model where a calibration and pose are given. Notes say what was found.
pub fn camera_frames(
    ds: &Dataset,
    ep: &Episode,
    first_stamp_s: f64,
    opts: &LoadOptions,
    notes: &mut Vec<String>,
) -> Result<Frames> {
    if ds.videos.is_empty() || opts.skip_images {
        return Ok((None, Vec::new(), None));
    }
    let wanted = opts.topics.0.get(&Role::Image);
    if let Some(w) = wanted {
        if !ds.videos.contains(w) {
            return Err(Mend::load(
                &[LoadOption::Topics],
                format!(
                    "{}: no video camera '{w}' (image=CAMERA names one of: {})",
                    ds.root.display(),
                    ds.videos.join(", ")
                ),
            )
            .into());
        }
    }
    let mut chosen = None;
    let mut others = Vec::new();
    let cache = opts.frame_cache_bytes.unwrap_or(FRAME_CACHE_BYTES);
    let mut found_all = episode_videos(ds, ep);
    if let Some(w) = wanted {
        // The camera asked for first: it is the one shown and modelled.
        found_all.sort_by_key(|f| f.as_ref().map_or(true, |v| &v.camera != w));
    }
    for found in found_all {
        let v = match found {
            Ok(v) => v,
            Err(e) => {
                notes.push(format!("video not read: {e:#}"));
                continue;
            }
        };
        let rel = v.file.strip_prefix(&ds.root).unwrap_or(&v.file).display();
        match VideoStream::open(&v.file) {
            Ok(stream) if !stream.decodable() => {
                notes.push(format!("camera {}: {rel}: {}", v.camera, stream.describe()))
            }
            Ok(stream) if chosen.is_none() => {
                let stream = Arc::new(stream);
                let store = ImageStore::of_video(
                    stream.clone(),
                    &v.camera,
                    (v.from_s, v.to_s),
                    first_stamp_s,
                    0,
                    cache,
                );
                notes.push(format!(
                    "camera {} (shown): {rel}: {}; this episode's {} frames from {:.3} s",
                    v.camera,
                    stream.describe(),
                    store.len(),
                    v.from_s
                ));
                let expected = ep.length;
                if expected > 0 && store.len().abs_diff(expected) > 1 {
                    notes.push(format!(
                        "camera {}: {} frames in the episode's stretch of the video, but the episode has {expected} rows; frames are placed by their own times",
                        v.camera,
                        store.len()
                    ));
                }
                chosen = Some(store);
            }
            Ok(stream) => {
                notes.push(format!(
                    "camera {}: {rel}: {} (shown beside the first; --topic image={} makes it the one the camera model is of)",
                    v.camera,
                    stream.describe(),
                    v.camera
                ));
                others.push(Arc::new(ImageStore::of_video(
                    Arc::new(stream),
                    &v.camera,
                    (v.from_s, v.to_s),
                    first_stamp_s,
                    0,
                    cache,
                )));
            }
            Err(e) => notes.push(format!("camera {}: {e:#}", v.camera)),
        }
    }
    let camera = camera_model(opts, chosen.is_some(), notes)?;
    Ok((chosen, others, camera))
}

/// The camera model a calibration (load option `camera_info`) and pose (`camera_pose`)
/// make: both or neither; without them, a note where frames are `shown`.
fn camera_model(
    opts: &LoadOptions,
    shown: bool,
    notes: &mut Vec<String>,
) -> Result<Option<CameraModel>> {
    Ok(match (&opts.camera_info, opts.camera_pose) {
        (Some(path), Some(pose)) => {
            let ci = crate::log::camera_info::read(path)?;
            let model = CameraModel::from_calibration(
                (ci.width, ci.height),
                &ci.k,
                &ci.p,
                &ci.header.frame_id,
                pose,
            )
            .map_err(|e| anyhow!("camera calibration {}: {e}", path.display()))?;
            notes.push(format!(
                "camera model from {} and the pose given",
                path.display()
            ));
            Some(model)
        }
        (None, None) if shown => {
            notes.push(
                "no camera model: a LeRobot dataset keeps no calibration; give --camera-info FILE.yaml and --camera-pose x,y,z,qx,qy,qz,qw for the attribution prior, projected goals and grounding"
                    .into(),
            );
            None
        }
        (Some(_), None) => {
            return Err(Mend::load(
                &[LoadOption::CameraPose],
                "a camera calibration was given without its pose: give --camera-pose x,y,z,qx,qy,qz,qw (the optical frame in the robot's base frame)".to_string(),
            )
            .into())
        }
        (None, Some(_)) => {
            return Err(Mend::load(
                &[LoadOption::CameraInfo],
                "a camera pose was given without its calibration: give --camera-info FILE.yaml (a ROS camera_info YAML)".to_string(),
            )
            .into())
        }
        (None, None) => None,
    })
}

/// The camera frames shown first, the other cameras' frames, and the first's camera.
type Frames = (
    Option<ImageStore>,
    Vec<Arc<ImageStore>>,
    Option<CameraModel>,
);
