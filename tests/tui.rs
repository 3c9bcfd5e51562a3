//! The workbench's panes, rendered with ratatui's TestBackend, and its key handling with
//! real workers: what each pane shows, that stepping back is exact, and the terminal
//! conventions (no colour under NO_COLOR, a too-small terminal says so).

mod common;

use funnel::inference::Config;
use funnel::pipeline::stepper::{RunInputs, Stepper};
use funnel::pipeline::PriorSpec;
use funnel::tui::state::{Mode, State};
use funnel::tui::theme::{ColorMode, Theme};
use funnel::tui::worker::Msg;
use funnel::tui::{panes, App};
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::style::Color;
use ratatui::Terminal;
use std::sync::Arc;
use std::time::Duration;

fn fixture() -> Arc<funnel::log::Demo> {
    common::fixture_demo()
}

fn inputs() -> RunInputs {
    RunInputs::new(
        PriorSpec::Baseline,
        Config {
            particles: 100,
            ..Default::default()
        },
        0,
        5,
    )
    .unwrap()
}

fn screen(st: &State, theme: &Theme, w: u16, h: u16) -> (Vec<String>, ratatui::buffer::Buffer) {
    let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
    term.draw(|f| panes::render(f, st, theme)).unwrap();
    let buf = term.backend().buffer().clone();
    let lines = (0..h)
        .map(|y| {
            (0..w)
                .map(|x| buf[(x, y)].symbol().to_string())
                .collect::<String>()
        })
        .collect();
    (lines, buf)
}

fn state_at(demo: &Arc<funnel::log::Demo>, t: usize) -> State {
    let mut s = Stepper::new(demo.clone(), inputs()).unwrap();
    s.seek(t);
    let mut st = State::new("inspection.mcap".into(), inputs(), "store".into(), false);
    let snap = s.snapshot();
    let (mut overlays, _) =
        funnel::tui::view::Overlays::new(demo.clone(), &PriorSpec::Baseline, None);
    let overlay = overlays.of(&snap);
    st.a.snap = Some(funnel::tui::view::ShownRun::update(None, snap, overlay));
    st.a.busy = None;
    st
}

#[test]
fn panes_show_the_run_so_far_and_the_final_program_with_its_cursor() {
    let demo = fixture();
    let theme = Theme::new(ColorMode::Indexed256);
    // Part-way: N_eff so far, the status line, a program forming.
    let st = state_at(&demo, 1500);
    let (lines, _) = screen(&st, &theme, 200, 60);
    let text = lines.join("\n");
    assert!(lines[0].contains("N_eff (N = 100) A "), "{}", lines[0]);
    assert!(
        text.contains("inspection.mcap | baseline N=100 seed 0 t 1500/4597 (14.99 s)"),
        "{text}"
    );
    assert!(text.contains("program so far, samples <"), "{text}");
    assert!(text.contains("camera t = 14.9"), "{text}");
    assert!(text.contains("joint 1/8 torso_lift_joint"));
    // The half-block image.
    assert!(text.matches('▀').count() > 1000);
    // At the end: the paper's program, the running instruction marked, K = 5.
    let st = state_at(&demo, demo.len());
    let (lines, _) = screen(&st, &theme, 200, 60);
    let text = lines.join("\n");
    assert!(text.contains("clusters: K = 5 of 65 controllers"), "{text}");
    assert!(
        text.contains("for _ in range(6):") && text.contains("palindrome([0, 1, 2, 3, 4])"),
        "{text}"
    );
    assert!(text.contains("▶ execute(4)"), "{text}");
    assert!(text.contains("symbol 4 at trace position 65/65"), "{text}");
    assert!(text.contains(" done |"));
    // Peaks are marked under the N_eff plot.
    assert!(lines.iter().take(20).any(|l| l.matches('▲').count() >= 20));
}

#[test]
fn help_is_generated_from_the_keymap_and_small_terminals_are_told() {
    let demo = fixture();
    let theme = Theme::new(ColorMode::Indexed256);
    let mut st = state_at(&demo, 10);
    st.mode = Mode::Help;
    let (lines, _) = screen(&st, &theme, 120, 50);
    let text = lines.join("\n");
    for (keys, what) in funnel::tui::keymap::help_lines() {
        assert!(text.contains(what), "help lacks '{what}'");
        assert!(text.contains(&keys), "help lacks keys '{keys}'");
    }
    let (lines, _) = screen(&st, &theme, 60, 20);
    assert!(
        lines.join(" ").contains("needs at least 80x24"),
        "{lines:?}"
    );
}

#[test]
fn no_color_uses_modifiers_only() {
    let demo = fixture();
    let theme = Theme::new(ColorMode::None);
    let st = state_at(&demo, 2000);
    let (lines, buf) = screen(&st, &theme, 160, 48);
    for cell in buf.content() {
        assert_eq!(
            (cell.fg, cell.bg),
            (Color::Reset, Color::Reset),
            "a coloured cell under NO_COLOR"
        );
    }
    // The image as a luminance ramp, the running instruction reversed.
    assert!(!lines.join("").contains('▀'));
    assert!(buf
        .content()
        .iter()
        .any(|c| c.modifier.contains(ratatui::style::Modifier::REVERSED)));
}

fn key(app: &mut App, c: char) {
    app.handle(Msg::Key(KeyEvent::new(
        KeyCode::Char(c),
        KeyModifiers::NONE,
    )));
}

/// Handle messages until the A side's snapshot is at step `t` (and nothing is in flight).
fn settle(app: &mut App, rx: &std::sync::mpsc::Receiver<Msg>, t: usize) {
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while app.state.a.snap.as_ref().is_none_or(|s| s.t != t)
        || app.state.sides().any(|s| s.in_flight)
    {
        let m = rx
            .recv_timeout(deadline.saturating_duration_since(std::time::Instant::now()))
            .expect("the worker answers");
        app.handle(m);
    }
}

#[test]
fn keys_step_forward_and_back_exactly_with_ab_in_lockstep() {
    let (tx, rx) = std::sync::mpsc::channel();
    let log = funnel::pipeline::LoadedLog::read(&common::fixture_log(), &Default::default());
    let mut app = App::new(
        log.unwrap(),
        inputs(),
        std::env::temp_dir().join("funnel-tui-test-store"),
        false,
        tx,
    );
    settle(&mut app, &rx, 0);
    for _ in 0..3 {
        key(&mut app, ']');
    }
    key(&mut app, 'L');
    settle(&mut app, &rx, 310);
    let forward = app.state.a.snap.as_ref().unwrap().n_eff.clone();
    key(&mut app, 'H');
    key(&mut app, 'h');
    settle(&mut app, &rx, 299);
    let back = app.state.a.snap.as_ref().unwrap().n_eff.clone();
    assert_eq!(&forward[..299], &back[..], "stepping back replays exactly");
    // A second run with another seed steps in lockstep.
    app.state.a.inputs.seed = 0;
    app.handle(Msg::Key(KeyEvent::new(
        KeyCode::Char(':'),
        KeyModifiers::NONE,
    )));
    for c in "b: seed=9".chars() {
        key(&mut app, c);
    }
    app.handle(Msg::Key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE)));
    assert!(
        app.state
            .message
            .as_deref()
            .unwrap_or("")
            .contains("A/B mode is off"),
        "{:?}",
        app.state.message
    );
    key(&mut app, 'b');
    assert!(app.state.b.is_some());
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    // B prepares the attribution prior (saliency of every frame), then catches up.
    while app
        .state
        .b
        .as_ref()
        .unwrap()
        .snap
        .as_ref()
        .is_none_or(|s| s.t != 299)
    {
        app.handle(
            rx.recv_timeout(deadline.saturating_duration_since(std::time::Instant::now()))
                .unwrap(),
        );
    }
    key(&mut app, 'l');
    while app
        .state
        .sides()
        .any(|s| s.snap.as_ref().is_none_or(|s| s.t != 300))
    {
        app.handle(rx.recv_timeout(Duration::from_secs(30)).unwrap());
    }
    let status = panes::status::status_text(&app.state);
    assert!(
        status.contains("B attribution N=100 seed 0 t 300/4597") && status.contains("A−B: N_eff"),
        "{status}"
    );
    // Esc never quits: it closes the help, and on the main screen says how to quit.
    let esc = |app: &mut App| app.handle(Msg::Key(KeyEvent::new(KeyCode::Esc, KeyModifiers::NONE)));
    key(&mut app, '?');
    assert_eq!(app.state.mode, Mode::Help);
    esc(&mut app);
    assert_eq!(app.state.mode, Mode::Main);
    esc(&mut app);
    assert!(!app.quit, "Esc on the main screen quit");
    assert!(app
        .state
        .message
        .as_deref()
        .unwrap_or("")
        .contains("q quits"));
    // After a rerun that is not saved, q asks once; the second q quits.
    app.handle(Msg::Key(KeyEvent::new(
        KeyCode::Char(':'),
        KeyModifiers::NONE,
    )));
    for c in "a: seed=3".chars() {
        key(&mut app, c);
    }
    app.handle(Msg::Key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE)));
    key(&mut app, 'q');
    assert!(!app.quit, "quit with an unsaved rerun without asking");
    assert!(
        app.state
            .message
            .as_deref()
            .unwrap_or("")
            .contains("not saved"),
        "{:?}",
        app.state.message
    );
    key(&mut app, 'q');
    assert!(app.quit);
}

#[test]
fn a_terminal_image_protocol_carries_the_frame_where_one_is_offered() {
    use ratatui_image::picker::{Picker, ProtocolType};
    let demo = fixture();
    let theme = Theme::new(ColorMode::TrueColor);
    let mut st = state_at(&demo, 900);
    let mut picker = Picker::halfblocks();
    picker.set_protocol_type(ProtocolType::Kitty);
    st.graphics = Some(funnel::tui::graphics::Graphics::with_picker(picker));
    let (lines, buf) = screen(&st, &theme, 200, 60);
    assert!(lines[0].contains("[kitty]"), "{}", lines[0]);
    // The kitty graphics escape sits in the camera pane's cells; no half blocks are drawn.
    assert!(
        buf.content().iter().any(|c| c.symbol().contains("\x1b_G")),
        "no kitty escape in the buffer"
    );
    assert!(!lines.join("").contains('▀'));
    // The composed image carries the saliency-free frame and the particle goals' crosses.
    let snap = st.a.snap.as_ref().unwrap();
    let view = funnel::tui::panes::camera::View {
        frame: snap.frame.as_deref().unwrap(),
        saliency: None,
        side: 64,
        projected: &snap.projected,
        other_projected: &[],
        grounded: None,
    };
    let img = funnel::tui::graphics::compose(&view).to_rgb8();
    let g = snap.projected[0];
    assert_eq!(
        img.get_pixel(g.u.round() as u32, g.v.round() as u32).0,
        [120, 255, 0]
    );
    // In A/B mode B's goals are drawn too, in their own colour.
    let b_goal = funnel::tui::view::ProjectedGoal {
        u: 10.0,
        v: 12.0,
        weight: 1.0,
    };
    let both = funnel::tui::panes::camera::View {
        other_projected: std::slice::from_ref(&b_goal),
        ..view
    };
    let img = funnel::tui::graphics::compose(&both).to_rgb8();
    assert_eq!(img.get_pixel(10, 12).0, [0, 200, 255]);
    assert_eq!(
        img.get_pixel(g.u.round() as u32, g.v.round() as u32).0,
        [120, 255, 0]
    );
}

#[test]
fn the_segment_strip_puts_funnel_and_the_baseline_on_the_plot_axis() {
    let demo = fixture();
    let theme = Theme::new(ColorMode::Indexed256);
    let mut st = state_at(&demo, demo.len());
    st.strip = true;
    let fit =
        funnel::baselines::lgs::fit(&demo, funnel::baselines::lgs::Form::Velocity, 8).unwrap();
    st.baseline = Some((
        format!("LGS K={}", fit.k),
        funnel::baselines::timeline::segments_of(&fit.labels, fit.first),
    ));
    let (lines, buf) = screen(&st, &theme, 200, 60);
    let funnel_row = lines
        .iter()
        .position(|l| l.contains(" Funnel "))
        .expect("Funnel row");
    assert!(lines[funnel_row + 1].contains(&format!(" LGS K={} ", fit.k)));
    // Both rows are filled across the plot, in as many colours as labels in view.
    let colours = |y: usize| {
        buf.content()[y * 200..(y + 1) * 200]
            .iter()
            .filter(|c| c.symbol() == "█")
            .map(|c| c.fg)
            .collect::<std::collections::HashSet<_>>()
            .len()
    };
    assert_eq!(colours(funnel_row), 5);
    assert!(colours(funnel_row + 1) >= 2);
}

#[test]
fn the_camera_pane_says_why_no_goals_are_drawn_without_a_robot_description() {
    let demo = fixture();
    let theme = Theme::new(ColorMode::Indexed256);
    let mut st = state_at(&demo, 1500);
    st.camera_note =
        Some("no goals drawn: the log has no robot description (give --urdf FILE)".into());
    let (lines, _) = screen(&st, &theme, 200, 60);
    let text = lines.join("\n");
    assert!(text.contains("no goals: no URDF (--urdf)"), "{text}");
    // A log with no camera frames has no camera pane: the plots take its width.
    let mut st = State::new("bag".into(), inputs(), "store".into(), false);
    let mut bare = (*demo).clone();
    bare.images = Arc::new(funnel::log::ImageStore::empty());
    let st_frame = state_at(&Arc::new(bare), 10);
    st.a = st_frame.a;
    st.camera_note =
        Some("no goals drawn: the log has no robot description (give --urdf FILE)".into());
    let (lines, _) = screen(&st, &theme, 200, 60);
    let text = lines.join("\n");
    assert!(!text.contains("no camera image"), "{text}");
    let neff_top = lines.iter().find(|l| l.contains("N_eff")).unwrap();
    assert!(neff_top.trim_end().ends_with('┐'), "{neff_top}");
    assert_eq!(neff_top.trim_end().chars().count(), 200, "{neff_top}");
}

#[test]
fn the_neff_pane_names_the_reading_and_marks_where_the_arm_held() {
    // A leader-arm demonstration: read as visits to goals, its holds on the time axis and
    // the reading's note under the clusters.
    let dir = tempfile::tempdir().unwrap();
    let opts = funnel::sim::ArmOptions {
        seed: 2,
        robot: "so101".into(),
        profile: funnel::sim::Profile::Teleop,
        shape: funnel::sim::Shape::Patrol,
        goals: 3,
        rate_hz: 40.0,
        rest_seconds: (0.5, 1.0),
        ..Default::default()
    };
    let robot = funnel::robot::RobotModel::bundled("so101").unwrap();
    let (scene, rec) = funnel::sim::simulate_arm(&robot, &opts);
    let path = dir.path().join("leader.mcap");
    let text = funnel::robot::select::bundled("so101").unwrap().text;
    funnel::sim::write_mcap_with(&path, &robot, Some(text), &scene, &rec, None).unwrap();
    let demo =
        Arc::new(funnel::log::load_demo(&path, &funnel::log::LoadOptions::default()).unwrap());
    let st = state_at(&demo, demo.len());
    let theme = Theme::new(ColorMode::Indexed256);
    let (lines, _) = screen(&st, &theme, 200, 60);
    let text = lines.join("\n");
    assert!(text.contains("reading: visits"), "{text}");
    let neff_bottom = lines
        .iter()
        .position(|l| l.contains("joint") || l.contains("θ"))
        .map(|joints_title| joints_title.saturating_sub(1))
        .unwrap_or(0);
    assert!(
        lines[..neff_bottom].iter().any(|l| l.contains('▁')),
        "holds are marked on the N_eff axis:\n{text}"
    );
    assert!(text.contains("motion:"), "{text}");
}

/// The fixture's eight joints renamed as two arms of four, with no camera.
fn two_armed_fixture() -> Arc<funnel::log::Demo> {
    let mut two = (*fixture()).clone();
    two.joint_names = (0..8)
        .map(|j| format!("{}_joint{}", if j < 4 { "left" } else { "right" }, j % 4))
        .collect();
    two.robot = funnel::robot::RobotModel::joint_space(&two.joint_names, &[]);
    two.camera = None;
    two.images = Arc::new(funnel::log::ImageStore::empty());
    Arc::new(two)
}

#[test]
fn a_two_armed_robot_gets_a_joint_strip_per_arm() {
    let mut st = state_at(&two_armed_fixture(), 800);
    st.joint = 5;
    let (lines, _) = screen(&st, &Theme::new(ColorMode::Indexed256), 200, 60);
    let text = lines.join("\n");
    assert!(text.contains("left arm, joint 2/4 left_joint1"), "{text}");
    assert!(text.contains("right arm, joint 2/4 right_joint1"), "{text}");
}

/// `A` on a two-armed robot: the engine explains each arm on its own, and the pane shows
/// each arm's controllers and program, a lane on the log's time axis, and what each arm
/// does at the step in view.
#[test]
fn the_two_arms_pane_shows_each_arms_controllers_on_one_time_axis() {
    let demo = two_armed_fixture();
    let log = funnel::pipeline::LoadedLog {
        path: "two-arms.mcap".into(),
        hash: "two-arms".into(),
        demo: demo.clone(),
        load_s: 0.0,
    };
    let (tx, rx) = std::sync::mpsc::channel();
    let mut app = App::new(
        log,
        inputs(),
        std::env::temp_dir().join("funnel-tui-arms-store"),
        false,
        tx,
    );
    settle(&mut app, &rx, 0);
    key(&mut app, 'A');
    assert!(app.state.arms_shown);
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    while app.state.arms.is_none() {
        let m = rx
            .recv_timeout(deadline.saturating_duration_since(std::time::Instant::now()))
            .expect("the arms come back");
        app.handle(m);
    }
    let both = app
        .state
        .arms
        .as_ref()
        .unwrap()
        .as_ref()
        .expect("both arms explained");
    let controllers: Vec<usize> = both
        .arms
        .iter()
        .map(|a| a.record.as_ref().map_or(0, |r| r.summary.controllers))
        .collect();
    assert!(controllers.iter().all(|&c| c >= 2), "{controllers:?}");
    for _ in 0..20 {
        key(&mut app, ']');
    }
    settle(&mut app, &rx, 2000);
    let (lines, _) = screen(&app.state, &Theme::new(ColorMode::Indexed256), 200, 60);
    let text = lines.join("\n");
    for (side, c) in ["left", "right"].iter().zip(&controllers) {
        assert!(
            text.contains(&format!("{side} arm: {c} controllers")),
            "{text}"
        );
    }
    let now = demo.times[1999];
    assert!(text.contains(&format!("at {now:.1} s: S")), "{text}");
    assert!(
        !text.contains("def execute"),
        "the pane replaces the program: {text}"
    );
    key(&mut app, 'A');
    let (lines, _) = screen(&app.state, &Theme::new(ColorMode::Indexed256), 200, 60);
    assert!(
        !lines.join("\n").contains("left arm: "),
        "A closes the pane"
    );
}

/// A v2.1 dataset of three episodes of one task (proportional moves between four places,
/// each held a while); episode 2 skips the third place.
fn write_small_dataset(root: &std::path::Path) -> Vec<usize> {
    let places = [
        [0.0, -0.5, 0.8, 0.3],
        [0.6, 0.2, 0.3, -0.4],
        [0.7, 0.5, 0.5, -0.6],
        [-0.5, 0.1, 0.6, 0.2],
    ];
    let plans: [&[usize]; 3] = [&[0, 1, 2, 3, 0], &[0, 1, 2, 3, 0], &[0, 1, 3, 0]];
    let mut lines = String::new();
    let mut lengths = Vec::new();
    for (e, plan) in plans.iter().enumerate() {
        let mut x: Vec<f64> = places[plan[0]].iter().map(|p| p - 0.3).collect();
        let mut rows: Vec<(usize, Vec<f64>, f64)> = Vec::new();
        for &p in plan.iter() {
            for _ in 0..70 {
                let t = rows.len() as f64 / 30.0;
                let noise = ((rows.len() * 7919 % 101) as f64 / 101.0 - 0.5) * 1e-4;
                rows.push((e, x.iter().map(|v| v + noise).collect(), t));
                for (xi, gi) in x.iter_mut().zip(&places[p]) {
                    *xi += 4.0 * (gi - *xi) / 30.0;
                }
            }
        }
        let table: Vec<(usize, &[f64], f64)> =
            rows.iter().map(|(e, p, t)| (*e, &p[..], *t)).collect();
        let mut df = common::frames(&table, 4, polars::prelude::DataType::Float32, 0);
        common::write_parquet(
            &root.join(format!("data/chunk-000/episode_{e:06}.parquet")),
            &mut df,
        );
        lines.push_str(&format!(
            "{{\"episode_index\": {e}, \"length\": {}}}\n",
            rows.len()
        ));
        lengths.push(rows.len());
    }
    std::fs::create_dir_all(root.join("meta")).unwrap();
    std::fs::write(root.join("meta/episodes.jsonl"), lines).unwrap();
    common::write_info_v2(
        root,
        "v2.1",
        "arm",
        30.0,
        plans.len(),
        serde_json::json!(["a", "b", "c", "d"]),
        None,
    );
    lengths
}

/// `D` on a dataset: every episode read together, the one unlike the others ranked
/// first; Enter opens an episode in place of the one on screen, `b` beside it as B.
#[test]
fn the_dataset_view_ranks_episodes_and_opens_one_or_two() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("task");
    let lengths = write_small_dataset(&root);
    let log = funnel::pipeline::LoadedLog::read(&root, &Default::default()).unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let mut app = App::new(log, inputs(), dir.path().join("store"), false, tx)
        .with_source(root.clone(), Default::default());
    settle(&mut app, &rx, 0);
    key(&mut app, 'D');
    assert_eq!(app.state.mode, Mode::Dataset);
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    while app.state.dataset.loading {
        let m = rx
            .recv_timeout(deadline.saturating_duration_since(std::time::Instant::now()))
            .expect("the dataset comes back");
        app.handle(m);
    }
    let view = &app.state.dataset;
    assert_eq!(view.error, None);
    assert_eq!(view.rows.len(), 3);
    assert_eq!(view.shared, (2, 3), "{:?}", view.task);
    assert_eq!(
        view.rows[0].episode, 2,
        "the episode that skips a place ranks first"
    );
    assert!(view.rows[0].distance > 0);
    let (lines, _) = screen(&app.state, &Theme::new(ColorMode::Indexed256), 200, 40);
    let text = lines.join("\n");
    assert!(text.contains("dataset: 3 episode(s)"), "{text}");
    assert!(text.contains(&view.rows[0].reason), "{text}");
    // Enter on the first row opens episode 2 in place of episode 0.
    app.handle(Msg::Key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE)));
    assert_eq!(app.state.mode, Mode::Main);
    settle(&mut app, &rx, 0);
    assert_eq!(app.state.a.snap.as_ref().unwrap().len, lengths[2]);
    // b on another row: episode 1 beside episode 2.
    key(&mut app, 'D');
    key(&mut app, 'j');
    let beside = app.state.dataset.rows[1].episode;
    key(&mut app, 'b');
    while app.state.b.as_ref().is_some_and(|b| b.snap.is_none()) {
        let m = rx.recv_timeout(Duration::from_secs(60)).expect("B answers");
        app.handle(m);
    }
    let b = app.state.b.as_ref().expect("B is on");
    assert_eq!(b.snap.as_ref().unwrap().len, lengths[beside]);
    assert_eq!(app.state.a.snap.as_ref().unwrap().len, lengths[2]);
}
