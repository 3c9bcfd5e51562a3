//! Joint samples from JointState messages. Most drivers publish every joint in each
//! message; some split a tick over several messages (arm and gripper from different nodes,
//! a driver that publishes its joints in groups), on one topic or several. Those parts are
//! assembled by stamp: a sample is made at each message of the part that names the most
//! modelled joints, and every other part contributes its latest message stamped no later
//! than a tolerance after it: half the shorter of the two parts' message intervals, so the
//! parts of one tick meet, and a slower part is held, never read ahead into a later tick.

use crate::mend::{LoadOption, Mend};
use anyhow::{bail, Result};
use std::collections::HashMap;
use std::sync::Arc;

/// One JointState message, before joints are matched to the model. Messages usually
/// repeat one list of names: it is kept once and shared.
pub(super) struct RawJoints {
    pub stamp_ns: u64,
    pub log_ns: u64,
    pub topic: Arc<str>,
    pub names: Arc<Vec<String>>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
}

/// The modelled joints at each sample, in time order.
pub(super) struct JointSamples {
    pub positions: Vec<f64>,
    /// From the messages, when every message used carries them.
    pub velocities: Option<Vec<f64>>,
    pub stamps: Vec<u64>,
    pub log_times: Vec<u64>,
}

impl JointSamples {
    /// Only the samples stamped from `from_ns` up to `to_ns`.
    pub(super) fn window(self, from_ns: u64, to_ns: u64) -> JointSamples {
        let keep: Vec<bool> = self
            .stamps
            .iter()
            .map(|&t| t >= from_ns && t <= to_ns)
            .collect();
        let dof = self.positions.len() / self.stamps.len().max(1);
        let rows = |v: Vec<f64>| -> Vec<f64> {
            v.chunks(dof.max(1))
                .zip(&keep)
                .filter(|(_, &k)| k)
                .flat_map(|(r, _)| r.iter().copied())
                .collect()
        };
        let kept = |v: Vec<u64>| -> Vec<u64> {
            v.into_iter()
                .zip(&keep)
                .filter(|(_, &k)| k)
                .map(|(x, _)| x)
                .collect()
        };
        JointSamples {
            positions: rows(self.positions),
            velocities: self.velocities.map(rows),
            stamps: kept(self.stamps),
            log_times: kept(self.log_times),
        }
    }
}

/// Messages that share one list of names (and topic): a part of a tick.
struct Part {
    topic: Arc<str>,
    names: Arc<Vec<String>>,
    /// Per modelled joint, where it sits in the names.
    index: Vec<Option<usize>>,
    /// Indices into the (time-ordered) messages.
    messages: Vec<usize>,
}

impl Part {
    fn covered(&self) -> usize {
        self.index.iter().filter(|i| i.is_some()).count()
    }
    fn interval_ns(&self, raw: &[RawJoints]) -> u64 {
        let mut d: Vec<u64> = self
            .messages
            .windows(2)
            .map(|w| raw[w[1]].stamp_ns.saturating_sub(raw[w[0]].stamp_ns))
            .filter(|d| *d > 0)
            .collect();
        if d.is_empty() {
            return 0;
        }
        d.sort_unstable();
        d[d.len() / 2]
    }
    fn label(&self) -> String {
        format!("{} [{}]", self.topic, self.names.join(", "))
    }
}

fn parts_of(raw: &[RawJoints], joint_names: &[String]) -> Vec<Part> {
    let mut parts: Vec<Part> = Vec::new();
    let mut last: Option<usize> = None;
    for (m, r) in raw.iter().enumerate() {
        let same = |p: &Part| {
            *p.topic == *r.topic && (Arc::ptr_eq(&p.names, &r.names) || *p.names == *r.names)
        };
        let found = match last {
            Some(i) if same(&parts[i]) => Some(i),
            _ => parts.iter().position(same),
        };
        let i = found.unwrap_or_else(|| {
            let pos: HashMap<&str, usize> = r
                .names
                .iter()
                .enumerate()
                .map(|(i, n)| (n.as_str(), i))
                .collect();
            parts.push(Part {
                topic: r.topic.clone(),
                names: r.names.clone(),
                index: joint_names
                    .iter()
                    .map(|n| pos.get(n.as_str()).copied())
                    .collect(),
                messages: Vec::new(),
            });
            parts.len() - 1
        });
        parts[i].messages.push(m);
        last = Some(i);
    }
    parts
}

/// The modelled joints' samples from time-ordered messages. `topics` names the joint
/// topics in messages and notes.
pub(super) fn assemble(
    raw: &[RawJoints],
    joint_names: &[String],
    topics: &str,
    notes: &mut Vec<String>,
) -> Result<JointSamples> {
    let dof = joint_names.len();
    let parts = parts_of(raw, joint_names);
    let whole: Vec<&Part> = parts.iter().filter(|p| p.covered() == dof).collect();
    if !whole.is_empty() {
        return Ok(from_whole_messages(raw, &whole, dof, notes));
    }
    let cover = Cover::choose(&parts, dof);
    let missing: Vec<&String> = joint_names
        .iter()
        .zip(&cover.source)
        .filter(|(_, s)| s.is_none())
        .map(|(n, _)| n)
        .collect();
    if !missing.is_empty() || cover.chosen.is_empty() {
        let named: Vec<&String> = {
            let mut v: Vec<&String> = parts.iter().flat_map(|p| p.names.iter()).collect();
            v.sort();
            v.dedup();
            v
        };
        return Err(Mend::load(&[LoadOption::Chain, LoadOption::Urdf, LoadOption::JointTopics], format!("no message on {topics} names modelled joint(s) {missing:?} (messages name {named:?}); \
             choose the chain (load option `chain`, BASE:TIP), give the robot's URDF (load option `urdf`), \
             or name the topics that carry them (load option `topics`, joints=TOPIC,TOPIC)")).into());
    }
    let (out, held) = cover.merge(raw, &parts, dof);
    if out.stamps.is_empty() {
        bail!(
            "the joint messages on {topics} never had every modelled joint at once: {} carry them in parts \
             that do not overlap in time",
            cover.chosen.iter().map(|&p| parts[p].label()).collect::<Vec<_>>().join("; ")
        );
    }
    notes.push(cover.describe(raw, &parts, &held));
    Ok(out)
}

/// Messages that name every modelled joint; any others are left out.
fn from_whole_messages(
    raw: &[RawJoints],
    whole: &[&Part],
    dof: usize,
    notes: &mut Vec<String>,
) -> JointSamples {
    let skipped = raw.len() - whole.iter().map(|p| p.messages.len()).sum::<usize>();
    if skipped > 0 {
        notes.push(format!(
            "{skipped} joint message(s) lacked a modelled joint and were skipped"
        ));
    }
    let mut part_of: Vec<Option<&Part>> = vec![None; raw.len()];
    for p in whole {
        for &m in &p.messages {
            part_of[m] = Some(p);
        }
    }
    let mut out = JointSamples::with_capacity(raw.len(), dof);
    let mut all_velocities = true;
    for (r, p) in raw.iter().zip(&part_of) {
        let Some(p) = p else { continue };
        out.push_positions(p.index.iter().map(|i| r.position[i.expect("whole")]));
        all_velocities &= r.velocity.len() == r.names.len();
        if all_velocities {
            out.push_velocities(p.index.iter().map(|i| r.velocity[i.expect("whole")]));
        }
        out.stamps.push(r.stamp_ns);
        out.log_times.push(r.log_ns);
    }
    if !all_velocities {
        out.velocities = None;
    }
    out
}

/// A tick split over parts: which part each modelled joint is read from (the part naming
/// most first) and the parts chosen, the first of them the primary whose stamps the
/// samples take.
struct Cover {
    source: Vec<Option<(usize, usize)>>,
    chosen: Vec<usize>,
}

/// What merging the parts found: the samples dropped before every part had arrived, the
/// oldest part held, and each other part with how far after a sample its tick may land.
struct Held {
    before_all: usize,
    worst_age_ns: u64,
    others: Vec<(usize, u64)>,
}

impl Cover {
    fn choose(parts: &[Part], dof: usize) -> Cover {
        let mut order: Vec<usize> = (0..parts.len()).collect();
        order.sort_by_key(|&i| {
            (
                std::cmp::Reverse(parts[i].covered()),
                std::cmp::Reverse(parts[i].messages.len()),
            )
        });
        let mut source: Vec<Option<(usize, usize)>> = vec![None; dof];
        let mut chosen: Vec<usize> = Vec::new();
        for &p in &order {
            let mut adds = false;
            for (j, s) in source.iter_mut().enumerate() {
                if s.is_none() {
                    if let Some(i) = parts[p].index[j] {
                        *s = Some((p, i));
                        adds = true;
                    }
                }
            }
            if adds {
                chosen.push(p);
            }
        }
        Cover { source, chosen }
    }

    /// One sample at each of the primary's messages, the other parts held at their latest
    /// message up to half a tick after it.
    fn merge(&self, raw: &[RawJoints], parts: &[Part], dof: usize) -> (JointSamples, Held) {
        let primary = self.chosen[0];
        let primary_interval = parts[primary].interval_ns(raw);
        let others: Vec<(usize, u64)> = self.chosen[1..]
            .iter()
            .map(|&p| {
                let own = parts[p].interval_ns(raw);
                let tick = match (primary_interval, own) {
                    (0, d) | (d, 0) => d,
                    (a, b) => a.min(b),
                };
                (p, tick / 2)
            })
            .collect();
        let mut cursor = vec![0usize; parts.len()];
        let mut held: Vec<Option<usize>> = vec![None; parts.len()];
        let mut out = JointSamples::with_capacity(parts[primary].messages.len(), dof);
        let mut all_velocities = true;
        let mut before_all = 0usize;
        let mut worst_age_ns = 0u64;
        for &m in &parts[primary].messages {
            let t = raw[m].stamp_ns;
            let mut complete = true;
            for &(p, tolerance) in &others {
                let msgs = &parts[p].messages;
                while cursor[p] < msgs.len() && raw[msgs[cursor[p]]].stamp_ns <= t + tolerance {
                    held[p] = Some(msgs[cursor[p]]);
                    cursor[p] += 1;
                }
                match held[p] {
                    Some(h) => worst_age_ns = worst_age_ns.max(t.saturating_sub(raw[h].stamp_ns)),
                    None => complete = false,
                }
            }
            if !complete {
                before_all += 1;
                continue;
            }
            let message_of = |p: usize| {
                if p == primary {
                    m
                } else {
                    held[p].expect("complete")
                }
            };
            out.push_positions(self.source.iter().map(|s| {
                let (p, i) = s.expect("covered");
                raw[message_of(p)].position[i]
            }));
            all_velocities &= self
                .chosen
                .iter()
                .all(|&p| raw[message_of(p)].velocity.len() == parts[p].names.len());
            if all_velocities {
                out.push_velocities(self.source.iter().map(|s| {
                    let (p, i) = s.expect("covered");
                    raw[message_of(p)].velocity[i]
                }));
            }
            out.stamps.push(t);
            out.log_times.push(raw[m].log_ns);
        }
        if !all_velocities {
            out.velocities = None;
        }
        let held = Held {
            before_all,
            worst_age_ns,
            others,
        };
        (out, held)
    }

    fn describe(&self, raw: &[RawJoints], parts: &[Part], held: &Held) -> String {
        let primary = self.chosen[0];
        let rate = |p: usize| {
            let d = parts[p].interval_ns(raw);
            if d > 0 {
                format!("{:.0} Hz", 1e9 / d as f64)
            } else {
                "one message".into()
            }
        };
        format!(
            "joint states assembled from {} parts: samples at the stamps of {} ({}), {}; the oldest part held was {:.1} ms old{}",
            self.chosen.len(),
            parts[primary].label(),
            rate(primary),
            held.others
                .iter()
                .map(|&(p, tol)| format!(
                    "{} ({}) held at its latest message up to {:.1} ms after each sample",
                    parts[p].label(),
                    rate(p),
                    tol as f64 * 1e-6
                ))
                .collect::<Vec<_>>()
                .join(", "),
            held.worst_age_ns as f64 * 1e-6,
            if held.before_all > 0 {
                format!("; {} sample(s) before every part had arrived were dropped", held.before_all)
            } else {
                String::new()
            }
        )
    }
}

impl JointSamples {
    fn with_capacity(n: usize, dof: usize) -> Self {
        JointSamples {
            positions: Vec::with_capacity(n * dof),
            velocities: Some(Vec::with_capacity(n * dof)),
            stamps: Vec::with_capacity(n),
            log_times: Vec::with_capacity(n),
        }
    }
    fn push_positions(&mut self, v: impl Iterator<Item = f64>) {
        self.positions.extend(v);
    }
    fn push_velocities(&mut self, v: impl Iterator<Item = f64>) {
        if let Some(out) = &mut self.velocities {
            out.extend(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(topic: &str, names: &[&str], stamp_ms: u64, pos: &[f64]) -> RawJoints {
        RawJoints {
            stamp_ns: stamp_ms * 1_000_000,
            log_ns: stamp_ms * 1_000_000,
            topic: Arc::from(topic),
            names: Arc::new(names.iter().map(|s| s.to_string()).collect()),
            position: pos.to_vec(),
            velocity: vec![],
        }
    }

    #[test]
    fn parts_of_a_tick_are_joined_and_a_slower_part_is_held() {
        let mut raw = Vec::new();
        // Arm at 100 Hz, gripper at 25 Hz on another topic, stamped 1 ms after the arm.
        for k in 0..20u64 {
            raw.push(msg("/arm", &["a", "b"], k * 10, &[k as f64, -(k as f64)]));
            if k % 4 == 0 {
                raw.push(msg("/grip", &["g"], k * 10 + 1, &[100.0 + k as f64]));
            }
        }
        raw.sort_by_key(|r| r.stamp_ns);
        let names: Vec<String> = ["a", "b", "g"].iter().map(|s| s.to_string()).collect();
        let mut notes = vec![];
        let s = assemble(&raw, &names, "/arm, /grip", &mut notes).unwrap();
        assert_eq!(s.stamps.len(), 20);
        // The gripper's message stamped 1 ms after the arm's is part of the same tick: it
        // lands within half the arm's interval (5 ms).
        assert_eq!(&s.positions[0..3], &[0.0, -0.0, 100.0]);
        // Sample 3 holds the gripper's message of tick 0; sample 4 takes tick 4's.
        assert_eq!(s.positions[3 * 3 + 2], 100.0);
        assert_eq!(s.positions[4 * 3 + 2], 104.0);
        assert!(s.velocities.is_none());
        assert!(notes[0].contains("assembled from 2 parts"), "{notes:?}");
    }

    #[test]
    fn a_part_is_never_read_ahead_of_its_data() {
        // The gripper starts at 50 ms: earlier arm samples are dropped, not filled in.
        let mut raw = Vec::new();
        for k in 0..10u64 {
            raw.push(msg("/js", &["a"], k * 10, &[k as f64]));
        }
        for k in 5..10u64 {
            raw.push(msg("/js", &["g"], k * 10 + 3, &[k as f64]));
        }
        raw.sort_by_key(|r| r.stamp_ns);
        let names: Vec<String> = ["a", "g"].iter().map(|s| s.to_string()).collect();
        let mut notes = vec![];
        let s = assemble(&raw, &names, "/js", &mut notes).unwrap();
        assert_eq!(s.stamps.first(), Some(&50_000_000));
        assert_eq!(s.stamps.len(), 5);
        assert!(
            notes[0].contains("5 sample(s) before every part"),
            "{notes:?}"
        );
    }

    #[test]
    fn a_joint_no_part_names_is_an_error_naming_it() {
        let raw = vec![
            msg("/js", &["a"], 0, &[0.0]),
            msg("/js", &["a"], 10, &[0.0]),
        ];
        let names: Vec<String> = ["a", "z"].iter().map(|s| s.to_string()).collect();
        let e = assemble(&raw, &names, "/js", &mut vec![])
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("\"z\"") && e.contains("joints=TOPIC,TOPIC"),
            "{e}"
        );
    }
}
