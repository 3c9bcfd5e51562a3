//! How much memory a run will take, known before it starts: a run that would not fit
//! stops at once with the estimate and a particle count that does fit, instead of
//! growing until the machine gives out.

use crate::inference::filter_bytes;
use std::fmt;

/// Where the ceiling a run is checked against comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MemoryLimit {
    /// Given by the user.
    Given(u64),
    /// What the system says is available (Linux `MemAvailable`), plus what this process
    /// already holds.
    Available(u64),
}

impl MemoryLimit {
    pub fn bytes(&self) -> u64 {
        match self {
            MemoryLimit::Given(b) | MemoryLimit::Available(b) => *b,
        }
    }

    /// The given limit, or else the available memory; `None` where the system does not
    /// say and none was given (then nothing is checked).
    pub fn resolve(given: Option<u64>) -> Option<MemoryLimit> {
        if let Some(b) = given {
            return Some(MemoryLimit::Given(b));
        }
        let available = read_meminfo_kb("MemAvailable:")?.saturating_mul(1024);
        Some(MemoryLimit::Available(
            available.saturating_add(resident_bytes().unwrap_or(0)),
        ))
    }
}

/// A run's expected peak memory, by part.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MemoryEstimate {
    pub particles: usize,
    pub joints: usize,
    pub steps: usize,
    /// What the process holds before the run: the program, the loaded demo, the frame
    /// cache's images so far.
    pub resident: u64,
    /// Particles, checkpoints and per-step reports of the filter.
    pub filter: u64,
    /// The attribution prior's saliency windows and its per-step candidate draws.
    pub prior: u64,
    /// The attribution prior's saliency entries the estimate counted (0: baseline).
    pub prior_windows: u64,
    /// Images decoded while the run goes on (the frame cache's ceiling less what it
    /// already holds) and the network's working memory, when the network makes saliency
    /// maps; else the saliency file read instead (mapped while it is read).
    pub images: u64,
    pub total: u64,
}

impl MemoryEstimate {
    /// `resident` is the process's resident size now; `prior_windows` the attribution
    /// prior's saliency entries (frames x window), 0 for the baseline; `image_cache` the
    /// most the frame cache will hold, with the network's working memory, if frames are
    /// to be decoded.
    pub fn new(
        particles: usize,
        joints: usize,
        steps: usize,
        checkpoint_every: usize,
        resident: u64,
        prior_windows: u64,
        image_cache: u64,
    ) -> Self {
        let filter = filter_bytes(particles, joints, steps, checkpoint_every);
        let prior = if prior_windows > 0 {
            // f32 weights, and per step two draws-long vectors of candidates and sums.
            prior_windows
                .saturating_mul(4)
                .saturating_add((particles as u64).saturating_mul(16))
        } else {
            0
        };
        MemoryEstimate {
            particles,
            joints,
            steps,
            resident,
            filter,
            prior,
            prior_windows,
            images: image_cache,
            total: resident
                .saturating_add(filter)
                .saturating_add(prior)
                .saturating_add(image_cache),
        }
    }

    /// The same run with another particle count.
    fn with_particles(&self, particles: usize, checkpoint_every: usize) -> Self {
        MemoryEstimate::new(
            particles,
            self.joints,
            self.steps,
            checkpoint_every,
            self.resident,
            self.prior_windows,
            self.images,
        )
    }

    /// Stop here if the run would not fit under `limit`.
    pub fn check(&self, limit: MemoryLimit, checkpoint_every: usize) -> Result<(), MemoryError> {
        if self.total <= limit.bytes() {
            return Ok(());
        }
        // The largest count that fits, by bisection (the estimate grows with the count),
        // rounded down to two significant digits so it reads as a setting.
        let (mut lo, mut hi) = (0usize, self.particles);
        while lo + 1 < hi {
            let mid = lo + (hi - lo) / 2;
            if self.with_particles(mid, checkpoint_every).total <= limit.bytes() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let fits = round_down_2_digits(lo);
        Err(MemoryError {
            estimate: self.clone(),
            limit,
            fits: (fits >= 2).then_some(fits),
        })
    }
}

fn round_down_2_digits(n: usize) -> usize {
    let mut scale = 1;
    while n / scale >= 100 {
        scale *= 10;
    }
    n / scale * scale
}

/// A run that would not fit in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryError {
    pub estimate: MemoryEstimate,
    pub limit: MemoryLimit,
    /// The most particles that fit (None: not even 2).
    pub fits: Option<usize>,
}

impl fmt::Display for MemoryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let e = &self.estimate;
        write!(
            f,
            "a run of {} particles over {} steps and {} joints needs about {} (filter {}, \
             prior {}, frames and saliency {}, already resident {}), more than the {} ",
            e.particles,
            e.steps,
            e.joints,
            human_bytes(e.total),
            human_bytes(e.filter),
            human_bytes(e.prior),
            human_bytes(e.images),
            human_bytes(e.resident),
            human_bytes(self.limit.bytes()),
        )?;
        match self.limit {
            MemoryLimit::Given(_) => write!(f, "memory limit given")?,
            MemoryLimit::Available(_) => write!(f, "this machine has available")?,
        }
        match self.fits {
            Some(n) => write!(f, "; at most {n} particles fit"),
            None => write!(f, "; not even 2 particles fit"),
        }
    }
}

impl std::error::Error for MemoryError {}

/// Bytes as a person reads them: 1.5 GB, 340 MB, 12 KB (powers of 1024).
pub fn human_bytes(b: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KB", "MB", "GB", "TB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else if v < 10.0 {
        format!("{v:.1} {}", UNITS[u])
    } else {
        format!("{v:.0} {}", UNITS[u])
    }
}

/// A size as the user writes it: `512M`, `4G`, `1.5GB`, `800000000` (bytes), powers of
/// 1024.
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let value: f64 = num
        .parse()
        .map_err(|_| format!("`{text}` is not a size (expected e.g. 512M, 4G)"))?;
    let scale: u64 = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 1,
        "K" | "KB" | "KIB" => 1 << 10,
        "M" | "MB" | "MIB" => 1 << 20,
        "G" | "GB" | "GIB" => 1 << 30,
        "T" | "TB" | "TIB" => 1 << 40,
        other => {
            return Err(format!(
                "unknown unit `{other}` in `{text}` (use K, M, G or T)"
            ))
        }
    };
    let bytes = value * scale as f64;
    if !(bytes >= 1.0) || bytes > u64::MAX as f64 {
        return Err(format!("`{text}` is not a usable size"));
    }
    Ok(bytes as u64)
}

/// This process's resident set now (Linux), in bytes.
pub fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    Some(pages * page.max(4096) as u64)
}

fn read_meminfo_kb(field: &str) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with(field))?;
    line[field.len()..].split_whitespace().next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_as_written() {
        assert_eq!(parse_bytes("512M"), Ok(512 << 20));
        assert_eq!(parse_bytes("1.5G"), Ok(3 << 29));
        assert_eq!(parse_bytes("4gb"), Ok(4 << 30));
        assert_eq!(parse_bytes("1000"), Ok(1000));
        assert!(parse_bytes("lots").is_err());
        assert!(parse_bytes("4Q").unwrap_err().contains("unknown unit"));
        assert!(parse_bytes("0").is_err());
    }

    #[test]
    fn a_run_too_large_is_refused_with_a_count_that_fits() {
        let e = MemoryEstimate::new(100_000_000, 8, 4597, 500, 20 << 20, 0, 0);
        assert!(e.total > 20 << 30, "{}", human_bytes(e.total));
        let err = e.check(MemoryLimit::Given(4 << 30), 500).unwrap_err();
        let fits = err.fits.unwrap();
        assert!(
            MemoryEstimate::new(fits, 8, 4597, 500, 20 << 20, 0, 0).total <= 4 << 30,
            "{fits}"
        );
        assert!(fits > 10_000_000 && fits < 100_000_000, "{fits}");
        let text = err.to_string();
        assert!(
            text.contains("memory limit given") && text.contains("particles fit"),
            "{text}"
        );
        assert!(e.check(MemoryLimit::Given(u64::MAX), 500).is_ok());
    }
}
