//! Saliency maps kept between runs, keyed by the log's and the model's content hashes:
//! the maps of a log are the same every time the same model looks at it, so the second
//! run (and the workbench's A/B start) reads them instead of running the network over
//! every frame again. Files are saliency sidecars (`funnel saliency`'s format), written
//! to a temporary name and renamed into place, so a crash never leaves a half file under
//! a real key.

use super::saliency::{read_saliency_each, SaliencyParams, SaliencyWriter, SALIENCY_TOPIC};
use super::{Model, INPUT_SIZE};
use crate::log::Demo;
use anyhow::{Context, Result};
use sha2::Digest;
use std::path::{Path, PathBuf};

/// Where cached maps live.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SaliencyCache {
    pub dir: PathBuf,
}

/// Where a run's saliency maps came from, for the run's output.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CacheUse {
    /// Read from this cache file.
    Hit(PathBuf),
    /// Made by the network and kept in this file.
    Stored(PathBuf),
    /// Made by the network; the cache could not be written (why).
    NotStored(String),
}

impl std::fmt::Display for CacheUse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CacheUse::Hit(p) => write!(f, "saliency maps read from the cache {}", p.display()),
            CacheUse::Stored(p) => write!(f, "saliency maps made and cached in {}", p.display()),
            CacheUse::NotStored(why) => write!(f, "saliency maps made; not cached: {why}"),
        }
    }
}

/// SHA-256 of a model's weights and metadata, hex.
pub fn model_hash(model_path: &Path) -> Result<String> {
    let (weights, meta) = Model::files(model_path);
    let mut h = sha2::Sha256::new();
    for p in [&weights, &meta] {
        let bytes = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// The model that makes a log's maps, and how it makes them: the model file (its hash
/// keys the cache), a way to load it when the cache has no maps, and the method.
pub struct MapSource<'a> {
    pub model_path: &'a Path,
    pub model: &'a dyn Fn() -> Result<Model>,
    pub params: &'a SaliencyParams,
}

/// Where [`SaliencyCache::maps_each`] hands the maps: `each` takes a map (stamp, width,
/// height, values); `restart` forgets those given so far (a cache file that failed part
/// way).
pub struct MapSink<'a> {
    pub each: &'a mut dyn FnMut(u64, usize, usize, Vec<f32>) -> Result<()>,
    pub restart: &'a mut dyn FnMut() -> Result<()>,
}

impl SaliencyCache {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        SaliencyCache { dir: dir.into() }
    }

    /// The file for one log, one model and one way of making maps.
    pub fn file(&self, log_hash: &str, model_hash: &str, params: &SaliencyParams) -> PathBuf {
        let short = |h: &str| h.chars().take(24).collect::<String>();
        self.dir.join("saliency").join(format!(
            "{}-{}-{}.mcap",
            short(log_hash),
            short(model_hash),
            params.tag()
        ))
    }

    /// Hand every map of the demo to `each` in time order: from the cache when it holds
    /// this log and model (one map per frame), else from the model, storing them. A
    /// cache file that cannot be read is made again.
    pub fn maps_each(
        &self,
        log_hash: &str,
        source: MapSource<'_>,
        demo: &Demo,
        progress: &dyn Fn(usize, usize),
        sink: MapSink<'_>,
    ) -> Result<CacheUse> {
        let MapSink { each, restart } = sink;
        let MapSource {
            model_path,
            model,
            params,
        } = source;
        let file = self.file(log_hash, &model_hash(model_path)?, params);
        if file.is_file() {
            let mut count = 0;
            let read = read_saliency_each(&file, SALIENCY_TOPIC, |stamp, w, h, map| {
                count += 1;
                each(stamp, w, h, map)
            });
            if read.is_ok() && count == demo.images.len() {
                progress(count, count);
                return Ok(CacheUse::Hit(file));
            }
            // Damaged or not this log's: start over from the network.
            restart()?;
        }
        let model = model()?;
        let tmp = file.with_extension(format!("tmp{}", std::process::id()));
        let mut writer = std::fs::create_dir_all(file.parent().expect("in the cache folder"))
            .map_err(anyhow::Error::from)
            .and_then(|_| SaliencyWriter::create(&tmp, "camera"))
            .map_err(|e| format!("{e:#}"));
        model.saliency_each(demo, params, progress, |stamp, map| {
            if let Ok(w) = writer.as_mut() {
                if let Err(e) = w.push(stamp, INPUT_SIZE, INPUT_SIZE, &map) {
                    writer = Err(format!("{e:#}"));
                }
            }
            each(stamp, INPUT_SIZE, INPUT_SIZE, map)
        })?;
        let stored = writer
            .and_then(|w| w.finish().map_err(|e| format!("{e:#}")))
            .and_then(|_| std::fs::rename(&tmp, &file).map_err(|e| e.to_string()));
        Ok(match stored {
            Ok(()) => CacheUse::Stored(file),
            Err(why) => {
                let _ = std::fs::remove_file(&tmp);
                CacheUse::NotStored(why)
            }
        })
    }

    /// Keep maps made elsewhere (a followed log's, made as its frames landed) as the
    /// cache's maps of this log and model: every frame's, in time order.
    pub fn store(
        &self,
        log_hash: &str,
        model_path: &Path,
        params: &SaliencyParams,
        maps: &[(u64, Vec<f32>)],
    ) -> Result<PathBuf> {
        let file = self.file(log_hash, &model_hash(model_path)?, params);
        let tmp = file.with_extension(format!("tmp{}", std::process::id()));
        let written = (|| {
            std::fs::create_dir_all(file.parent().expect("in the cache folder"))?;
            let mut w = SaliencyWriter::create(&tmp, "camera")?;
            for (stamp, map) in maps {
                w.push(*stamp, INPUT_SIZE, INPUT_SIZE, map)?;
            }
            w.finish()?;
            std::fs::rename(&tmp, &file)?;
            anyhow::Ok(())
        })();
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written.with_context(|| format!("keeping saliency maps in {}", file.display()))?;
        Ok(file)
    }
}
