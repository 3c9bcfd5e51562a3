//! `funnel run --follow`: explain a log while it is being recorded.

use super::run::{self, RunArgs};

use crate::pipeline::live::{Ending, Follower, LiveRun};
use anyhow::{bail, Result};
use std::time::{Duration, Instant};

/// CPU seconds this process has used (user and system).
pub(crate) fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes the struct it is given and nothing else.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return 0.0;
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(u.ru_utime) + secs(u.ru_stime)
}

/// Lags from a chunk landing to its samples explained (the filter has run over them)
/// and to the symbols read on them, and CPU use, while following.
#[derive(Default)]
pub(crate) struct FollowStats {
    pub(crate) lags: Vec<f64>,
    pub(crate) symbol_lags: Vec<f64>,
    pub(crate) updates: usize,
}

impl FollowStats {
    pub(crate) fn summary(&self, cpu: f64, wall: f64) -> String {
        let spread = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(|a, b| a.total_cmp(b));
            (v[v.len() / 2] * 1e3, v[v.len() - 1] * 1e3)
        };
        let lag = if self.lags.is_empty() {
            "no chunk was explained live".to_string()
        } else {
            let (median, worst) = spread(&self.lags);
            format!(
                "lag from a chunk landing to its samples explained: median {median:.0} ms, worst {worst:.0} ms over {} chunks",
                self.lags.len()
            )
        };
        let symbols = if self.symbol_lags.is_empty() {
            String::new()
        } else {
            let (median, worst) = spread(&self.symbol_lags);
            format!(
                "; to the controllers read on them: median {median:.0} ms, worst {worst:.0} ms over {} readings",
                self.symbol_lags.len()
            )
        };
        format!(
            "followed: {lag}{symbols}; CPU {:.0}% of one core over {:.1} s",
            100.0 * cpu / wall.max(1e-9),
            wall
        )
    }
}

/// What the user has been shown of the symbols so far.
#[derive(Default)]
struct Printed {
    trace: Vec<usize>,
    program: Vec<String>,
    behind_said: bool,
}

pub(crate) fn follow_run(a: RunArgs) -> Result<()> {
    let opts = a.load.options()?;
    let inputs = a.method.inputs()?;
    if !(a.quiet_after.is_finite() && a.quiet_after > 0.0) {
        bail!(
            "--quiet-after is a number of seconds above 0, got {}",
            a.quiet_after
        );
    }
    // Live lines go to stdout, unless stdout is for the final record (--json).
    let json = a.json;
    let say = |line: &str| {
        if json {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    };
    let quiet = Duration::from_secs_f64(a.quiet_after);
    let mut follower = Follower::new(&a.log, opts, inputs, quiet);
    let mut shown = Printed::default();
    let mut stats = FollowStats::default();
    let poll = Duration::from_millis(a.poll_ms.max(1));
    let (wall0, cpu0) = (Instant::now(), cpu_seconds());
    let mut waiting: Option<String> = None;
    let mut reading_lag: Option<f64> = None;
    say(&format!(
        "following {}: new chunks are explained as they land; the whole log once the writer closes it (or after {} s without new data)",
        a.log.display(),
        a.quiet_after
    ));
    let ending = loop {
        let found = follower.poll(true)?;
        if let Some(why) = &found.restarted {
            say(&format!("note: {why}"));
            shown = Printed::default();
        }
        if let Some((u, _)) = &found.updated {
            waiting = None;
            stats.updates += 1;
            if let Some(why) = &u.restarted {
                say(&format!(
                    "scales derived again ({why}): the filter runs again from the first step"
                ));
            }
            if let (Some(lag), true) = (found.landed, u.stepped > 0) {
                stats.lags.push(lag.as_secs_f64());
            }
            // A reading covers what had landed when it started.
            if let (Some(lag), Some(took)) = (reading_lag, u.symbols_read) {
                stats.symbol_lags.push(lag + took);
                reading_lag = None;
            }
            if u.symbols_started {
                reading_lag = found.landed.map(|l| l.as_secs_f64());
            }
            report(follower.live(), &mut shown, &say);
        }
        if let Some(m) = found.not_yet {
            if waiting.as_ref() != Some(&m) {
                say(&format!("waiting for more of the log: {m}"));
                waiting = Some(m);
            }
        }
        if let Some(ending) = found.ended {
            break ending;
        }
        std::thread::sleep(poll);
    };
    let summary = stats.summary(cpu_seconds() - cpu0, wall0.elapsed().as_secs_f64());
    if ending == Ending::Closed {
        say("the writer closed the log: explaining the whole of it");
    }
    let finished = follower.finish(ending)?;
    if let Some(note) = &finished.note {
        say(&format!("note: {note}"));
    }
    if let Some(m) = &finished.maps {
        eprintln!("{m}");
    }
    let job = finished.job;
    eprintln!("{summary}");
    run::explain_job(job, &a)
}

/// Print controllers newly confirmed and the program when it changed.
fn report(live: &LiveRun, shown: &mut Printed, say: &dyn Fn(&str)) {
    let Some(s) = live.stepper() else { return };
    let demo = s.demo();
    if !shown.behind_said {
        let scales = &s.prepared().scales;
        let behind = LiveRun::behind(demo, scales);
        say(&format!(
            "the filter runs {behind} samples ({:.2} s) behind the newest: a step draws goals from the next M = {} states, and velocities need ±{} samples around it",
            behind as f64 * scales.sample_interval,
            scales.horizon,
            demo.velocity_half_window
        ));
        shown.behind_said = true;
    }
    let Some(so_far) = s.so_far() else { return };
    let sym = &so_far.symbols;
    let time_of = |sample: usize| demo.times.get(sample).copied().unwrap_or(0.0);
    let keep = shown
        .trace
        .iter()
        .zip(&sym.trace)
        .take_while(|(a, b)| a == b)
        .count();
    if keep < shown.trace.len() {
        say(&format!(
            "  symbols read again on more data: trace now {}",
            sym.trace
                .iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(",")
        ));
    } else {
        for k in keep..sym.trace.len() {
            let start = if k == 0 { 0 } else { sym.boundaries[k - 1] };
            say(&format!(
                "  {:8.2} s  controller {} confirmed (explained to {:.2} s of {:.2} s)",
                time_of(start),
                sym.trace[k],
                time_of(s.t().saturating_sub(1)),
                time_of(demo.len() - 1)
            ));
        }
    }
    shown.trace = sym.trace.clone();
    let program: Vec<String> = so_far
        .listing
        .iter()
        .map(|l| format!("{}{}", "  ".repeat(l.depth + 2), l.text))
        .collect();
    if program != shown.program {
        say(&format!(
            "  program so far (samples before {:.2} s):",
            time_of(so_far.upto)
        ));
        for line in &program {
            say(line);
        }
        shown.program = program;
    }
}
