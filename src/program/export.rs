//! Program exports: Python in the style of the paper's Listing 1, and JSON of the AST.

use super::{Node, Program};
use std::fmt::Write;

pub fn to_json(program: &Program) -> serde_json::Value {
    serde_json::to_value(program).expect("program AST serialises")
}

/// Runnable Python: define `execute(c)` and run the file. Loop variables and palindrome
/// lists are numbered by nesting depth so nested structures do not collide.
pub fn to_python(program: &Program) -> String {
    let mut out = String::new();
    out.push_str("# Program induced by Funnel. Define execute(c) to run controller c.\n");
    out.push_str("def execute(c):\n    print(c)\n\n");
    let mut counter = 0;
    emit(program, 0, &mut counter, &mut out);
    out
}

fn emit(program: &Program, depth: usize, counter: &mut usize, out: &mut String) {
    let pad = "    ".repeat(depth);
    let mut in_sequence = false;
    for node in program {
        match node {
            Node::Execute { symbol } => {
                if !in_sequence {
                    writeln!(out, "{pad}# Simple sequence").unwrap();
                    in_sequence = true;
                }
                writeln!(out, "{pad}execute({symbol})").unwrap();
            }
            Node::Loop { count, body } => {
                in_sequence = false;
                *counter += 1;
                writeln!(out, "{pad}# Looping sequence").unwrap();
                writeln!(out, "{pad}for j{} in range({count}):", *counter).unwrap();
                emit(body, depth + 1, counter, out);
            }
            Node::Palindrome { list } => {
                in_sequence = false;
                *counter += 1;
                let c = *counter;
                let items: Vec<String> = list.iter().map(|s| s.to_string()).collect();
                writeln!(out, "{pad}# Palindromic sequence").unwrap();
                writeln!(out, "{pad}c_list{c} = [{}]", items.join(",")).unwrap();
                writeln!(out, "{pad}count = 0").unwrap();
                writeln!(out, "{pad}for k in range(len(c_list{c})*2-1):").unwrap();
                writeln!(out, "{pad}    execute(c_list{c}[count])").unwrap();
                writeln!(out, "{pad}    if (k >= len(c_list{c})-1):").unwrap();
                writeln!(out, "{pad}        count = count-1").unwrap();
                writeln!(out, "{pad}    else:").unwrap();
                writeln!(out, "{pad}        count = count+1").unwrap();
            }
        }
    }
    if program.is_empty() {
        writeln!(out, "{pad}pass").unwrap();
    }
}
