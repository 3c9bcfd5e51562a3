//! Comparison tables over stored runs: the paper's Table I and more, per group, with the
//! difference between two groups paired run by run and a sign test over the pairs.

use crate::pipeline::record::RunRecord;
use anyhow::{bail, Result};
use serde::Serialize;
use std::collections::BTreeMap;

/// What runs are grouped by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum By {
    Prior,
    Seed,
    Log,
    #[serde(rename = "N")]
    Particles,
    /// How an executed program was driven (grounded, end-to-end), for `funnel execute` runs.
    Method,
    /// Where switches came from: the filter or change-point detection.
    Segmenter,
}

impl std::str::FromStr for By {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "prior" => Ok(By::Prior),
            "seed" => Ok(By::Seed),
            "log" => Ok(By::Log),
            "N" | "n" | "particles" => Ok(By::Particles),
            "method" => Ok(By::Method),
            "segmenter" => Ok(By::Segmenter),
            other => Err(format!(
                "'{other}' is not a grouping (prior, seed, log, N, method, segmenter)"
            )),
        }
    }
}

impl By {
    fn name(self) -> &'static str {
        match self {
            By::Prior => "prior",
            By::Seed => "seed",
            By::Log => "log",
            By::Particles => "N",
            By::Method => "method",
            By::Segmenter => "segmenter",
        }
    }
    fn value(self, r: &RunRecord) -> String {
        match self {
            By::Prior => r.spec.prior.clone(),
            By::Seed => r.spec.seed.to_string(),
            By::Log => r.spec.log.clone(),
            By::Particles => r.spec.particles.to_string(),
            By::Method => r
                .execution
                .as_ref()
                .map_or("-".into(), |e| e.method.clone()),
            By::Segmenter => r.spec.segmenter.clone(),
        }
    }
}

/// The figures compared, in table order: (key, label, value of a run).
type Metric = (&'static str, &'static str, fn(&RunRecord) -> Option<f64>);
pub const METRICS: [Metric; 12] = [
    ("n_eff_mean", "N_eff mean", |r| Some(r.summary.n_eff.mean)),
    ("n_eff_max", "N_eff max", |r| Some(r.summary.n_eff.max)),
    ("n_eff_min", "N_eff min", |r| Some(r.summary.n_eff.min)),
    ("n_eff_iqr", "N_eff IQR", |r| Some(r.summary.n_eff.iqr)),
    ("controllers", "controllers", |r| {
        Some(r.summary.controllers as f64)
    }),
    ("k", "K", |r| Some(r.summary.k as f64)),
    ("program_size", "program size", |r| {
        Some(r.summary.program_size as f64)
    }),
    ("f1", "boundary F1", |r| r.score.as_ref().map(|s| s.f1)),
    ("exact", "exact-program rate", |r| {
        r.score
            .as_ref()
            .map(|s| if s.program_matches { 1.0 } else { 0.0 })
    }),
    ("controllers_per_move", "controllers per block move", |r| {
        r.stages.as_ref().and_then(|s| s.controllers_per_move())
    }),
    ("runtime_s", "runtime s", |r| Some(r.runtime_s())),
    ("execution_success", "execution success", |r| {
        r.execution
            .as_ref()
            .map(|e| if e.success { 1.0 } else { 0.0 })
    }),
];

#[derive(Debug, Clone, Serialize)]
pub struct Stat {
    pub mean: f64,
    pub sd: f64,
    pub count: usize,
}

impl Stat {
    fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = if v.len() > 1 {
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        Some(Stat {
            mean,
            sd,
            count: v.len(),
        })
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Group {
    pub group: String,
    pub runs: usize,
    /// By metric key; absent where no run of the group has the figure.
    pub metrics: BTreeMap<String, Stat>,
}

/// Group A minus group B on one figure, over runs paired on everything but the grouping.
#[derive(Debug, Clone, Serialize)]
pub struct Difference {
    /// mean(A) − mean(B) over all runs of each group.
    pub diff: f64,
    /// Pairs of runs that differ only in the grouping (same log, seed, N, config...).
    pub pairs: usize,
    pub paired_mean: Option<f64>,
    pub paired_sd: Option<f64>,
    pub a_higher: usize,
    pub b_higher: usize,
    /// Two-sided exact sign test over the pairs that are not ties.
    pub sign_test_p: Option<f64>,
    /// The same sign in a clear majority of pairs: p < 0.05.
    pub holds: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub by: Vec<By>,
    pub runs: usize,
    pub groups: Vec<Group>,
    /// With exactly two groups: A (first) minus B (second), by metric key.
    pub a: Option<String>,
    pub b: Option<String>,
    pub difference: BTreeMap<String, Difference>,
}

/// P(X ≤ k) for X ~ Binomial(n, 1/2), doubled and capped at 1.
fn sign_test(a: usize, b: usize) -> f64 {
    let n = a + b;
    let k = a.min(b);
    let mut c = 1.0f64; // C(n, 0)
    let mut cum = 0.0;
    for i in 0..=k {
        if i > 0 {
            c *= (n - i + 1) as f64 / i as f64;
        }
        cum += c;
    }
    (2.0 * cum / 2f64.powi(n as i32)).min(1.0)
}

/// Everything that identifies a run's job except the grouping dimensions.
fn pair_key(r: &RunRecord, by: &[By]) -> String {
    let s = &r.spec;
    let dims = [
        (By::Log, s.log_hash.clone()),
        (By::Prior, s.prior.clone()),
        (By::Particles, s.particles.to_string()),
        (By::Seed, s.seed.to_string()),
    ];
    // Executions of one program on one scene by two methods are different logs: pair
    // them by source run and scene instead.
    let exec = by.contains(&By::Method);
    let mut k: Vec<String> = dims
        .into_iter()
        .filter(|(d, _)| !by.contains(d) && (!exec || *d != By::Log))
        .map(|(_, v)| v)
        .collect();
    if let (true, Some(e)) = (exec, &r.execution) {
        k.extend([e.source_run.clone(), format!("{:?}", e.scene_seed)]);
    }
    // The config repeats N: compare the rest of it.
    // The config repeats N and the segmenter: compare the rest of it.
    let config = match s.config_toml.parse::<toml::Table>() {
        Ok(mut t) => {
            t.remove("particles");
            if let Some(toml::Value::Table(seg)) = t.get_mut("segments") {
                seg.remove("segmenter");
            }
            t.to_string()
        }
        Err(_) => s.config_toml.clone(),
    };
    if !by.contains(&By::Segmenter) {
        k.push(s.segmenter.clone());
    }
    k.extend([s.method.clone(), s.tolerance.to_string(), config]);
    k.join("\u{1f}")
}

pub fn compare(runs: &[RunRecord], by: &[By]) -> Result<Comparison> {
    if runs.is_empty() {
        bail!("no runs to compare");
    }
    if by.is_empty() {
        bail!("group by at least one of prior, seed, log, N");
    }
    let label = |r: &RunRecord| {
        by.iter()
            .map(|b| {
                if by.len() == 1 {
                    b.value(r)
                } else {
                    format!("{}={}", b.name(), b.value(r))
                }
            })
            .collect::<Vec<_>>()
            .join(",")
    };
    // Runs in the order of their jobs, not of when they finished (a parallel sweep saves
    // them in any order): sums over a group then add in the same order every time, and
    // the same runs give the same table to the last bit.
    let mut ordered: Vec<&RunRecord> = runs.iter().collect();
    ordered.sort_by_cached_key(|r| (r.spec.key(), r.id.clone()));
    let mut members: BTreeMap<String, Vec<&RunRecord>> = BTreeMap::new();
    for r in ordered {
        members.entry(label(r)).or_default().push(r);
    }
    // Numeric groups (seed, N) in numeric order.
    let mut names: Vec<String> = members.keys().cloned().collect();
    names.sort_by(|a, b| match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => x.total_cmp(&y),
        _ => a.cmp(b),
    });
    let groups: Vec<Group> = names
        .iter()
        .map(|g| {
            let rs = &members[g];
            let metrics = METRICS
                .iter()
                .filter_map(|(key, _, f)| {
                    let v: Vec<f64> = rs
                        .iter()
                        .filter_map(|r| f(r))
                        .filter(|x| x.is_finite())
                        .collect();
                    Stat::of(&v).map(|s| (key.to_string(), s))
                })
                .collect();
            Group {
                group: g.clone(),
                runs: rs.len(),
                metrics,
            }
        })
        .collect();
    let mut difference = BTreeMap::new();
    let (mut a_name, mut b_name) = (None, None);
    if groups.len() == 2 {
        let (a, b) = (&members[&groups[0].group], &members[&groups[1].group]);
        a_name = Some(groups[0].group.clone());
        b_name = Some(groups[1].group.clone());
        // The first run of each pair key on either side.
        let mut b_by_key: BTreeMap<String, &RunRecord> = BTreeMap::new();
        for r in b.iter() {
            b_by_key.entry(pair_key(r, by)).or_insert(r);
        }
        let mut seen = std::collections::HashSet::new();
        let pairs: Vec<(&RunRecord, &RunRecord)> = a
            .iter()
            .filter_map(|r| {
                let k = pair_key(r, by);
                if !seen.insert(k.clone()) {
                    return None;
                }
                b_by_key.get(&k).map(|o| (*r, *o))
            })
            .collect();
        for (key, _, f) in METRICS {
            let (Some(sa), Some(sb)) = (groups[0].metrics.get(key), groups[1].metrics.get(key))
            else {
                continue;
            };
            let d: Vec<f64> = pairs
                .iter()
                .filter_map(|(x, y)| Some(f(x)? - f(y)?))
                .filter(|v| v.is_finite())
                .collect();
            let a_higher = d.iter().filter(|v| **v > 0.0).count();
            let b_higher = d.iter().filter(|v| **v < 0.0).count();
            let st = Stat::of(&d);
            let p = (a_higher + b_higher > 0).then(|| sign_test(a_higher, b_higher));
            difference.insert(
                key.to_string(),
                Difference {
                    diff: sa.mean - sb.mean,
                    pairs: d.len(),
                    paired_mean: st.as_ref().map(|s| s.mean),
                    paired_sd: st.as_ref().map(|s| s.sd),
                    a_higher,
                    b_higher,
                    sign_test_p: p,
                    holds: p.is_some_and(|p| p < 0.05),
                },
            );
        }
    }
    Ok(Comparison {
        by: by.to_vec(),
        runs: runs.len(),
        groups,
        a: a_name,
        b: b_name,
        difference,
    })
}

fn num(x: f64) -> String {
    if x.abs() >= 100.0 {
        format!("{x:.1}")
    } else if x.abs() >= 1.0 {
        format!("{x:.2}")
    } else {
        format!("{x:.3}")
    }
}

/// Rows of the comparison, metric by metric: cells for each group, then the difference.
fn cells(c: &Comparison) -> (Vec<String>, Vec<Vec<String>>) {
    let mut header = vec!["metric".to_string()];
    header.extend(
        c.groups
            .iter()
            .map(|g| format!("{} ({} runs)", g.group, g.runs)),
    );
    let two = c.groups.len() == 2;
    if two {
        header.extend([
            "A − B".into(),
            "pairs".into(),
            "A>B / B>A".into(),
            "sign p".into(),
            "holds".into(),
        ]);
    }
    let mut rows = Vec::new();
    for (key, label, _) in METRICS {
        if c.groups.iter().all(|g| !g.metrics.contains_key(key)) {
            continue;
        }
        let mut row = vec![label.to_string()];
        for g in &c.groups {
            row.push(g.metrics.get(key).map_or("-".into(), |s| {
                if s.count > 1 {
                    format!("{} ± {} ({})", num(s.mean), num(s.sd), s.count)
                } else {
                    format!("{} ({})", num(s.mean), s.count)
                }
            }));
        }
        if two {
            match c.difference.get(key) {
                Some(d) => row.extend([
                    num(d.diff),
                    d.pairs.to_string(),
                    format!("{} / {}", d.a_higher, d.b_higher),
                    d.sign_test_p.map_or("-".into(), |p| {
                        if p < 0.001 {
                            "<0.001".into()
                        } else {
                            format!("{p:.3}")
                        }
                    }),
                    if d.holds { "yes".into() } else { "no".into() },
                ]),
                None => row.extend(std::iter::repeat_n("-".to_string(), 5)),
            }
        }
        rows.push(row);
    }
    (header, rows)
}

pub fn to_table(c: &Comparison) -> String {
    let (header, rows) = cells(c);
    let width = |i: usize| {
        std::iter::once(&header[i])
            .chain(rows.iter().map(|r| &r[i]))
            .map(|s| s.chars().count())
            .max()
            .unwrap_or(0)
    };
    let widths: Vec<usize> = (0..header.len()).map(width).collect();
    let line = |r: &[String]| {
        r.iter()
            .enumerate()
            .map(|(i, s)| {
                if i == 0 {
                    format!("{s:<w$}", w = widths[i])
                } else {
                    format!("{s:>w$}", w = widths[i])
                }
            })
            .collect::<Vec<_>>()
            .join("  ")
    };
    let mut out = format!(
        "{} runs grouped by {}\n",
        c.runs,
        c.by.iter().map(|b| b.name()).collect::<Vec<_>>().join(",")
    );
    out.push_str(&line(&header));
    out.push('\n');
    for r in &rows {
        out.push_str(line(r).trim_end());
        out.push('\n');
    }
    if let (Some(a), Some(b)) = (&c.a, &c.b) {
        out.push_str(&format!(
            "A = {a}, B = {b}; pairs are runs that differ only in the grouping; holds: sign test over the pairs, p < 0.05\n"
        ));
    }
    out
}

pub fn to_markdown(c: &Comparison) -> String {
    let (header, rows) = cells(c);
    let mut out = format!("| {} |\n", header.join(" | "));
    out.push_str(&format!(
        "|{}\n",
        header
            .iter()
            .enumerate()
            .map(|(i, _)| if i == 0 { "---|" } else { "---:|" })
            .collect::<String>()
    ));
    for r in rows {
        out.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    out
}

/// A CSV field, quoted when it must be.
pub(crate) fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Long form: one line per group and metric, then one per difference.
pub fn to_csv(c: &Comparison) -> String {
    let mut out =
        String::from("kind,group,metric,mean,sd,count,pairs,a_higher,b_higher,sign_test_p,holds\n");
    for g in &c.groups {
        for (key, _, _) in METRICS {
            if let Some(s) = g.metrics.get(key) {
                out.push_str(&format!(
                    "group,{},{key},{},{},{},,,,,\n",
                    csv_field(&g.group),
                    s.mean,
                    s.sd,
                    s.count
                ));
            }
        }
    }
    if let (Some(a), Some(b)) = (&c.a, &c.b) {
        for (key, d) in &c.difference {
            out.push_str(&format!(
                "difference,{},{key},{},{},,{},{},{},{},{}\n",
                csv_field(&format!("{a} - {b}")),
                d.diff,
                d.paired_sd.map_or(String::new(), |v| v.to_string()),
                d.pairs,
                d.a_higher,
                d.b_higher,
                d.sign_test_p.map_or(String::new(), |v| v.to_string()),
                d.holds
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn sign_test_values() {
        // 15 of 20 one way: 2 * P(X <= 5) = 0.0414
        assert!((super::sign_test(15, 5) - 0.041389).abs() < 1e-5);
        assert_eq!(super::sign_test(3, 3), 1.0);
        assert!((super::sign_test(5, 0) - 0.0625).abs() < 1e-12);
    }
}
