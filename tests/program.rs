use funnel::program::{
    expand, find_best_repeat, find_best_repeat_naive, induce, to_json, to_python, Node,
};
use proptest::prelude::*;

fn paper_trace() -> Vec<usize> {
    let unit = [2, 1, 4, 0, 3, 0, 4, 1, 2, 3];
    let mut t: Vec<usize> = unit.iter().cycle().take(60).copied().collect();
    t.extend([2, 1, 4, 0, 3]);
    t
}

#[test]
fn the_papers_trace_gives_the_papers_program() {
    let p = induce(&paper_trace());
    let expected = vec![
        Node::Loop {
            count: 6,
            body: vec![
                Node::Palindrome {
                    list: vec![2, 1, 4, 0, 3],
                },
                Node::Execute { symbol: 3 },
            ],
        },
        Node::Execute { symbol: 2 },
        Node::Execute { symbol: 1 },
        Node::Execute { symbol: 4 },
        Node::Execute { symbol: 0 },
        Node::Execute { symbol: 3 },
    ];
    assert_eq!(p, expected);
    assert_eq!(expand(&p), paper_trace());
    let json = to_json(&p);
    assert_eq!(json[0]["type"], "loop");
    assert_eq!(json[0]["count"], 6);
    assert_eq!(
        json[0]["body"][0]["list"],
        serde_json::json!([2, 1, 4, 0, 3])
    );
}

#[test]
fn short_palindromes_stay_sequences_and_nested_loops_form() {
    // 1 2 3 2 1 is a palindrome of 5: too short.
    assert!(induce(&[1, 2, 3, 2, 1])
        .iter()
        .all(|n| matches!(n, Node::Execute { .. })));
    // (1 2)x3 3 (1 2)x3 3 -> loop 2 [loop 3 [1 2], 3]
    let t = [1, 2, 1, 2, 1, 2, 3, 1, 2, 1, 2, 1, 2, 3];
    let p = induce(&t);
    assert_eq!(
        p,
        vec![Node::Loop {
            count: 2,
            body: vec![
                Node::Loop {
                    count: 3,
                    body: vec![Node::Execute { symbol: 1 }, Node::Execute { symbol: 2 }]
                },
                Node::Execute { symbol: 3 }
            ]
        }]
    );
    assert_eq!(expand(&p), t);
    assert!(induce(&[]).is_empty());
}

/// Runs the exported Python and checks it executes the trace.
#[test]
fn python_export_runs_and_replays_the_trace() {
    let trace = paper_trace();
    let src = to_python(&induce(&trace));
    assert!(
        src.contains("for j1 in range(6):") && src.contains("c_list2 = [2,1,4,0,3]"),
        "{src}"
    );
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(&src)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed: Vec<usize> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| l.trim().parse().unwrap())
        .collect();
    assert_eq!(printed, trace);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn expanding_an_induced_program_gives_the_trace_back(trace in proptest::collection::vec(0usize..4, 0..120)) {
        prop_assert_eq!(expand(&induce(&trace)), trace);
    }

    #[test]
    fn structured_traces_round_trip(unit in proptest::collection::vec(0usize..6, 1..8), reps in 1usize..6, tail in proptest::collection::vec(0usize..6, 0..8)) {
        let mut trace: Vec<usize> = Vec::new();
        for _ in 0..reps { trace.extend(&unit); let mut r = unit.clone(); r.reverse(); trace.extend(r); }
        trace.extend(&tail);
        prop_assert_eq!(expand(&induce(&trace)), trace);
    }

    #[test]
    fn the_fast_repeat_search_agrees_with_the_exhaustive_one(seq in proptest::collection::vec(0u32..3, 0..60)) {
        prop_assert_eq!(find_best_repeat(&seq), find_best_repeat_naive(&seq));
    }
}
