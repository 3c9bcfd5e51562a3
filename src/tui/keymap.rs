//! Every key the workbench knows, in one table: the event loop dispatches from it and the
//! help screen is generated from it.

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Quit,
    /// Close the open view or prompt; never quits.
    Close,
    Help,
    Forward(usize),
    Back(usize),
    PlayPause,
    Faster,
    Slower,
    Start,
    End,
    NextPeak,
    PrevPeak,
    JumpTime,
    NextJoint,
    PrevJoint,
    Settings,
    ToggleAb,
    Save,
    Compare,
    ExportTrace,
    ExportProgram,
    ToggleMouse,
    ToggleBaseline,
    ToggleArms,
    Dataset,
    Live,
    NextCamera,
}

impl Action {
    pub fn describe(self) -> &'static str {
        match self {
            Action::Quit => "quit (asks once when a rerun is unsaved; closes the open view)",
            Action::Close => "close the open view, prompt or message (never quits)",
            Action::Help => "this help",
            Action::Forward(1) => "step forward 1",
            Action::Forward(10) => "step forward 10",
            Action::Forward(_) => "step forward 100",
            Action::Back(1) => "step back 1 (exactly)",
            Action::Back(10) => "step back 10",
            Action::Back(_) => "step back 100",
            Action::PlayPause => "run / pause",
            Action::Faster => "play faster",
            Action::Slower => "play slower",
            Action::Start => "go to the first step",
            Action::End => "run to the end",
            Action::NextPeak => "next N_eff peak (controller)",
            Action::PrevPeak => "previous N_eff peak",
            Action::JumpTime => "jump to a time (seconds)",
            Action::NextJoint => "next joint in the joint plot",
            Action::PrevJoint => "previous joint",
            Action::Settings => {
                "rerun with another prior, seed, N or setting (a: or b: for one side)"
            }
            Action::ToggleAb => "A/B: a second run in lockstep (the other prior)",
            Action::Save => "save the run as a session",
            Action::Compare => "compare view of the session store",
            Action::ExportTrace => "export the trace (CSV)",
            Action::ExportProgram => "export the program (Python)",
            Action::ToggleMouse => "mouse on/off (off lets the terminal select text)",
            Action::ToggleBaseline => "segment strip: Funnel against the linear-Gaussian baseline",
            Action::Dataset => {
                "dataset view: its episodes against the task's program (Enter opens, b beside)"
            }
            Action::ToggleArms => "two arms: each arm's own run, on one time axis",
            Action::Live => "following a recording: back to the newest step, and stay with it",
            Action::NextCamera => "next camera, where the recording has several",
        }
    }
}

pub struct Binding {
    pub code: KeyCode,
    /// Shift (or an upper-case letter) is part of the key.
    pub shift: bool,
    pub action: Action,
}

const fn k(c: char, action: Action) -> Binding {
    Binding {
        code: KeyCode::Char(c),
        shift: false,
        action,
    }
}
const fn key(code: KeyCode, shift: bool, action: Action) -> Binding {
    Binding {
        code,
        shift,
        action,
    }
}

pub const BINDINGS: &[Binding] = &[
    k('?', Action::Help),
    k('q', Action::Quit),
    key(KeyCode::Esc, false, Action::Close),
    k('l', Action::Forward(1)),
    key(KeyCode::Right, false, Action::Forward(1)),
    k('L', Action::Forward(10)),
    key(KeyCode::Right, true, Action::Forward(10)),
    k(']', Action::Forward(100)),
    key(KeyCode::PageDown, false, Action::Forward(100)),
    k('h', Action::Back(1)),
    key(KeyCode::Left, false, Action::Back(1)),
    k('H', Action::Back(10)),
    key(KeyCode::Left, true, Action::Back(10)),
    k('[', Action::Back(100)),
    key(KeyCode::PageUp, false, Action::Back(100)),
    k(' ', Action::PlayPause),
    k('+', Action::Faster),
    k('=', Action::Faster),
    k('-', Action::Slower),
    k('g', Action::Start),
    key(KeyCode::Home, false, Action::Start),
    k('G', Action::End),
    key(KeyCode::End, false, Action::End),
    k('n', Action::NextPeak),
    k('p', Action::PrevPeak),
    k('t', Action::JumpTime),
    k('j', Action::NextJoint),
    key(KeyCode::Down, false, Action::NextJoint),
    k('k', Action::PrevJoint),
    key(KeyCode::Up, false, Action::PrevJoint),
    k(':', Action::Settings),
    k('b', Action::ToggleAb),
    k('s', Action::Save),
    k('c', Action::Compare),
    k('e', Action::ExportTrace),
    k('E', Action::ExportProgram),
    k('m', Action::ToggleMouse),
    k('v', Action::ToggleBaseline),
    k('A', Action::ToggleArms),
    k('D', Action::Dataset),
    k('f', Action::Live),
    k('C', Action::NextCamera),
];

/// What a key does in the compare view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompareAction {
    Close,
    NextSortColumn,
    ReverseSort,
    Filter,
    Down(usize),
    Up(usize),
}

impl CompareAction {
    pub fn describe(self) -> &'static str {
        match self {
            CompareAction::Close => "back to the run",
            CompareAction::NextSortColumn => "sort by the next column",
            CompareAction::ReverseSort => "reverse the sort",
            CompareAction::Filter => "filter rows (text in any column)",
            CompareAction::Down(1) => "next row",
            CompareAction::Down(_) => "20 rows down",
            CompareAction::Up(1) => "previous row",
            CompareAction::Up(_) => "20 rows up",
        }
    }
}

pub const COMPARE_BINDINGS: &[(KeyCode, CompareAction)] = &[
    (KeyCode::Esc, CompareAction::Close),
    (KeyCode::Char('q'), CompareAction::Close),
    (KeyCode::Char('c'), CompareAction::Close),
    (KeyCode::Char('s'), CompareAction::NextSortColumn),
    (KeyCode::Char('S'), CompareAction::ReverseSort),
    (KeyCode::Char('/'), CompareAction::Filter),
    (KeyCode::Down, CompareAction::Down(1)),
    (KeyCode::Char('j'), CompareAction::Down(1)),
    (KeyCode::PageDown, CompareAction::Down(20)),
    (KeyCode::Up, CompareAction::Up(1)),
    (KeyCode::Char('k'), CompareAction::Up(1)),
    (KeyCode::PageUp, CompareAction::Up(20)),
];

/// The compare view's action of a key, if any.
pub fn compare_action_of(code: KeyCode) -> Option<CompareAction> {
    COMPARE_BINDINGS
        .iter()
        .find(|(c, _)| *c == code)
        .map(|(_, a)| *a)
}

/// The action of a key press, if any.
pub fn action_of(ev: &KeyEvent) -> Option<Action> {
    if ev.modifiers.contains(KeyModifiers::CONTROL) {
        return (ev.code == KeyCode::Char('c')).then_some(Action::Quit);
    }
    let shift = ev.modifiers.contains(KeyModifiers::SHIFT);
    BINDINGS
        .iter()
        .find(|b| {
            b.code == ev.code
                && match b.code {
                    // Characters carry their own case; terminals differ on reporting SHIFT.
                    KeyCode::Char(_) => true,
                    _ => b.shift == shift,
                }
        })
        .map(|b| b.action)
}

fn key_name(b: &Binding) -> String {
    let base = match b.code {
        KeyCode::Char(' ') => "space".to_string(),
        KeyCode::Char(c) => c.to_string(),
        KeyCode::Left => "←".into(),
        KeyCode::Right => "→".into(),
        KeyCode::Up => "↑".into(),
        KeyCode::Down => "↓".into(),
        KeyCode::PageUp => "PgUp".into(),
        KeyCode::PageDown => "PgDn".into(),
        KeyCode::Home => "Home".into(),
        KeyCode::End => "End".into(),
        KeyCode::Esc => "Esc".into(),
        other => format!("{other:?}"),
    };
    if b.shift {
        format!("shift-{base}")
    } else {
        base
    }
}

/// Each action once with all its keys, in table order.
fn grouped<A: PartialEq + Copy>(
    keys: impl Iterator<Item = (String, A)>,
    describe: impl Fn(A) -> &'static str,
) -> Vec<(String, &'static str)> {
    let mut out: Vec<(A, Vec<String>)> = Vec::new();
    for (name, action) in keys {
        match out.iter_mut().find(|(a, _)| *a == action) {
            Some((_, keys)) => keys.push(name),
            None => out.push((action, vec![name])),
        }
    }
    out.into_iter()
        .map(|(a, keys)| (keys.join(" "), describe(a)))
        .collect()
}

/// The help text of the main screen.
pub fn help_lines() -> Vec<(String, &'static str)> {
    grouped(
        BINDINGS.iter().map(|b| (key_name(b), b.action)),
        Action::describe,
    )
}

/// The help text of the compare view.
pub fn compare_help_lines() -> Vec<(String, &'static str)> {
    grouped(
        COMPARE_BINDINGS
            .iter()
            .map(|(c, a)| (key_name(&key(*c, false, Action::Close)), *a)),
        CompareAction::describe,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_key_is_bound_twice() {
        let mut seen = std::collections::HashSet::new();
        for b in BINDINGS {
            assert!(
                seen.insert((format!("{:?}", b.code), b.shift)),
                "{:?} is bound twice (again to {:?})",
                b.code,
                b.action
            );
        }
    }

    #[test]
    fn every_action_has_one_help_line_and_keys_resolve() {
        let lines = help_lines();
        let mut seen = std::collections::HashSet::new();
        for (keys, text) in &lines {
            assert!(seen.insert(*text), "{text} twice");
            assert!(!keys.is_empty());
        }
        assert_eq!(
            action_of(&KeyEvent::new(KeyCode::Char('l'), KeyModifiers::NONE)),
            Some(Action::Forward(1))
        );
        assert_eq!(
            action_of(&KeyEvent::new(KeyCode::Right, KeyModifiers::SHIFT)),
            Some(Action::Forward(10))
        );
        assert_eq!(
            action_of(&KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL)),
            Some(Action::Quit)
        );
        // Esc closes things; it is never a way out of the workbench.
        assert_eq!(
            action_of(&KeyEvent::new(KeyCode::Esc, KeyModifiers::NONE)),
            Some(Action::Close)
        );
        let compare = compare_help_lines();
        assert!(compare
            .iter()
            .any(|(k, t)| k.contains('/') && t.contains("filter")));
        assert_eq!(compare_action_of(KeyCode::Esc), Some(CompareAction::Close));
    }
}
