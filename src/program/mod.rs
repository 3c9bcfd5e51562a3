//! Program induction over a symbol trace (paper, Program induction): counted loops for
//! repeated consecutive sub-sequences, palindromes walked up and back, and simple
//! sequences for what remains.

mod cursor;
mod export;
mod induce;

pub use cursor::{cursor, listing, Cursor, ListingLine};
pub use export::{to_json, to_python};
pub use induce::{find_best_repeat, find_best_repeat_naive, induce, Repeat};

/// A program: instructions run in order.
pub type Program = Vec<Node>;

#[derive(Debug, Clone, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Node {
    /// Run controller `symbol` to its goal.
    Execute { symbol: usize },
    /// Run `body` `count` times.
    Loop { count: usize, body: Program },
    /// Walk `list` from the first to the last element and back down to the first:
    /// `a b c` runs as `a b c b a`. The last element is the palindrome's centre.
    Palindrome { list: Vec<usize> },
}

/// The trace a program runs: expanding an induced program gives its trace back exactly.
pub fn expand(program: &[Node]) -> Vec<usize> {
    let mut out = Vec::new();
    expand_into(program, &mut out);
    out
}

fn expand_into(program: &[Node], out: &mut Vec<usize>) {
    for node in program {
        match node {
            Node::Execute { symbol } => out.push(*symbol),
            Node::Loop { count, body } => {
                for _ in 0..*count {
                    expand_into(body, out);
                }
            }
            Node::Palindrome { list } => {
                out.extend(list.iter().copied());
                out.extend(list.iter().rev().skip(1).copied());
            }
        }
    }
}

/// Instructions in a program, counting each node once (a compactness measure).
pub fn size(program: &[Node]) -> usize {
    program
        .iter()
        .map(|n| match n {
            Node::Loop { body, .. } => 1 + size(body),
            _ => 1,
        })
        .sum()
}
