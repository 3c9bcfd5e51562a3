use super::{Node, Program};
use std::collections::HashMap;

/// Palindromes shorter than this stay simple sequences (the paper: longer than 6).
pub const MIN_PALINDROME: usize = 7;

/// A run of `count` consecutive copies of `seq[start..start + period]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Repeat {
    pub start: usize,
    pub period: usize,
    pub count: usize,
}

impl Repeat {
    /// Which of two repeats is replaced first: the one that repeats most; then the one
    /// covering more of the trace; then the earliest; then the shorter period.
    fn better_than(&self, other: &Repeat) -> bool {
        (
            self.count,
            self.count * self.period,
            std::cmp::Reverse(self.start),
            std::cmp::Reverse(self.period),
        ) > (
            other.count,
            other.count * other.period,
            std::cmp::Reverse(other.start),
            std::cmp::Reverse(other.period),
        )
    }
}

/// The exhaustive search the paper describes, cubic in the trace length; the reference
/// that `find_best_repeat` must agree with.
pub fn find_best_repeat_naive<T: PartialEq>(seq: &[T]) -> Option<Repeat> {
    let n = seq.len();
    let mut best: Option<Repeat> = None;
    for period in 1..=n / 2 {
        for start in 0..n {
            let mut count = 1;
            while start + (count + 1) * period <= n
                && seq[start + count * period..start + (count + 1) * period]
                    == seq[start..start + period]
            {
                count += 1;
            }
            let r = Repeat {
                start,
                period,
                count,
            };
            if count >= 2 && best.is_none_or(|b| r.better_than(&b)) {
                best = Some(r);
            }
        }
    }
    best
}

/// The same answer in O(n log n) comparisons for typical traces: a repeat of period p
/// spans two copies, so it contains a pair (q, q + p) with q a multiple of p. Checking
/// only those pairs and extending each match both ways finds every maximal run of
/// period p; the earliest start of a run repeats most.
pub fn find_best_repeat(seq: &[u32]) -> Option<Repeat> {
    let n = seq.len();
    let mut best: Option<Repeat> = None;
    for period in 1..=n / 2 {
        // The best possible count for this period cannot beat the best so far.
        if let Some(b) = best {
            if n / period < b.count {
                break;
            }
        }
        let mut q = 0;
        while q + period < n {
            if seq[q] != seq[q + period] {
                q += period;
                continue;
            }
            let mut lo = q;
            while lo > 0 && seq[lo - 1] == seq[lo - 1 + period] {
                lo -= 1;
            }
            let mut hi = q; // last index j with seq[j] == seq[j + period]
            while hi + 1 + period < n && seq[hi + 1] == seq[hi + 1 + period] {
                hi += 1;
            }
            let span = hi + 1 + period - lo;
            let count = span / period;
            if count >= 2 {
                let r = Repeat {
                    start: lo,
                    period,
                    count,
                };
                if best.is_none_or(|b| r.better_than(&b)) {
                    best = Some(r);
                }
            }
            // Skip the checkpoints inside this run.
            q = ((hi + 1) / period + 1) * period;
        }
    }
    best
}

/// Interns nodes so that sequences compare as integers.
#[derive(Default)]
struct Interner {
    ids: HashMap<Node, u32>,
    nodes: Vec<Node>,
}

impl Interner {
    fn id(&mut self, node: Node) -> u32 {
        if let Some(&i) = self.ids.get(&node) {
            return i;
        }
        let i = self.nodes.len() as u32;
        self.ids.insert(node.clone(), i);
        self.nodes.push(node);
        i
    }
}

/// Replace repeats by loops, the most repeated first, inside and outside each loop,
/// until none remain.
fn compress_loops(mut seq: Vec<u32>, interner: &mut Interner) -> Vec<u32> {
    while let Some(r) = find_best_repeat(&seq) {
        let body_ids = compress_loops(seq[r.start..r.start + r.period].to_vec(), interner);
        let body = finish(&body_ids, interner);
        let id = interner.id(Node::Loop {
            count: r.count,
            body,
        });
        seq.splice(r.start..r.start + r.count * r.period, [id]);
    }
    seq
}

/// The longest odd palindrome of at least `MIN_PALINDROME` symbols (earliest on ties),
/// by Manacher's algorithm. Returns (start, length).
fn longest_palindrome(s: &[usize]) -> Option<(usize, usize)> {
    let n = s.len();
    let mut rad = vec![0usize; n];
    let (mut l, mut r) = (0usize, 0usize); // rightmost palindrome [l, r)
    for i in 0..n {
        let mut k = if i < r {
            rad[l + r - 1 - i].min(r - i - 1)
        } else {
            0
        };
        while i + k + 1 < n && i > k && s[i + k + 1] == s[i - k - 1] {
            k += 1;
        }
        rad[i] = k;
        if i + k + 1 > r {
            l = i - k;
            r = i + k + 1;
        }
    }
    let mut best: Option<(usize, usize)> = None;
    for (i, &k) in rad.iter().enumerate() {
        let len = 2 * k + 1;
        if len >= MIN_PALINDROME && best.is_none_or(|(_, bl)| len > bl) {
            best = Some((i - k, len));
        }
    }
    best
}

/// Palindromes in a run of plain executions; the rest stays a simple sequence.
fn palindromes(run: &[usize], out: &mut Program) {
    match longest_palindrome(run) {
        Some((start, len)) => {
            palindromes(&run[..start], out);
            out.push(Node::Palindrome {
                list: run[start..start + len / 2 + 1].to_vec(),
            });
            palindromes(&run[start + len..], out);
        }
        None => out.extend(run.iter().map(|&symbol| Node::Execute { symbol })),
    }
}

/// Turn interned ids back into nodes, finding palindromes in each run of executions.
fn finish(ids: &[u32], interner: &Interner) -> Program {
    let mut out = Program::new();
    let mut run: Vec<usize> = Vec::new();
    for &id in ids {
        match &interner.nodes[id as usize] {
            Node::Execute { symbol } => run.push(*symbol),
            other => {
                palindromes(&run, &mut out);
                run.clear();
                out.push(other.clone());
            }
        }
    }
    palindromes(&run, &mut out);
    out
}

/// Induce a program from a symbol trace.
pub fn induce(trace: &[usize]) -> Program {
    let mut interner = Interner::default();
    let ids: Vec<u32> = trace
        .iter()
        .map(|&symbol| interner.id(Node::Execute { symbol }))
        .collect();
    let ids = compress_loops(ids, &mut interner);
    finish(&ids, &interner)
}
