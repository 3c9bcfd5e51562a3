//! Where a program is at a given trace position, and a compact listing whose lines the
//! cursor names: what a viewer needs to highlight the instruction running now.

use super::{Node, Program};

/// One line of the listing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ListingLine {
    pub depth: usize,
    pub text: String,
    /// Indices from the top level down to this node.
    pub path: Vec<usize>,
}

/// The instruction running at one trace position.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cursor {
    /// Node indices from the top level down to the innermost node (an execute or a
    /// palindrome).
    pub path: Vec<usize>,
    /// Iteration of each enclosing loop, outermost first.
    pub iterations: Vec<usize>,
    /// Within a palindrome: the step of its walk up and back (0-based).
    pub walk: Option<usize>,
    /// The symbol executed.
    pub symbol: usize,
}

/// Trace positions one pass of `node` covers.
fn length(node: &Node) -> usize {
    match node {
        Node::Execute { .. } => 1,
        Node::Loop { count, body } => count * body.iter().map(length).sum::<usize>(),
        Node::Palindrome { list } => (2 * list.len()).saturating_sub(1),
    }
}

/// The instruction that executes trace position `position`, or `None` past the end.
pub fn cursor(program: &Program, position: usize) -> Option<Cursor> {
    let mut c = Cursor {
        path: Vec::new(),
        iterations: Vec::new(),
        walk: None,
        symbol: 0,
    };
    locate(program, position, &mut c).then_some(c)
}

fn locate(program: &[Node], mut p: usize, c: &mut Cursor) -> bool {
    for (i, node) in program.iter().enumerate() {
        let len = length(node);
        if p >= len {
            p -= len;
            continue;
        }
        c.path.push(i);
        return match node {
            Node::Execute { symbol } => {
                c.symbol = *symbol;
                true
            }
            Node::Palindrome { list } => {
                let k = if p < list.len() {
                    p
                } else {
                    2 * (list.len() - 1) - p
                };
                c.walk = Some(p);
                c.symbol = list[k];
                true
            }
            Node::Loop { body, .. } => {
                let body_len: usize = body.iter().map(length).sum();
                c.iterations.push(p / body_len);
                locate(body, p % body_len, c)
            }
        };
    }
    false
}

/// A compact, Python-like listing: one line per node.
pub fn listing(program: &Program) -> Vec<ListingLine> {
    let mut out = Vec::new();
    list_into(program, 0, &mut Vec::new(), &mut out);
    out
}

fn list_into(program: &[Node], depth: usize, path: &mut Vec<usize>, out: &mut Vec<ListingLine>) {
    for (i, node) in program.iter().enumerate() {
        path.push(i);
        let text = match node {
            Node::Execute { symbol } => format!("execute({symbol})"),
            Node::Loop { count, .. } => format!("for _ in range({count}):"),
            Node::Palindrome { list } => {
                format!(
                    "palindrome([{}])",
                    list.iter()
                        .map(|s| s.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        };
        out.push(ListingLine {
            depth,
            text,
            path: path.clone(),
        });
        if let Node::Loop { body, .. } = node {
            list_into(body, depth + 1, path, out);
        }
        path.pop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::program::{expand, induce};

    #[test]
    fn the_cursor_runs_through_the_expanded_trace() {
        let trace: Vec<usize> = [2, 1, 4, 0, 3, 0, 4, 1, 2, 3]
            .iter()
            .cycle()
            .take(60)
            .copied()
            .chain([7, 8])
            .collect();
        let p = induce(&trace);
        assert_eq!(expand(&p), trace);
        for (i, &s) in trace.iter().enumerate() {
            let c = cursor(&p, i).unwrap();
            assert_eq!(c.symbol, s, "position {i}");
            assert!(listing(&p).iter().any(|l| l.path == c.path));
        }
        assert!(cursor(&p, trace.len()).is_none());
    }
}
