//! The live view (`agv view`), headless: egui_kittest drives the window's panels on wgpu
//! (lavapipe) with the loop running on its own thread. Snapshots of the panels are compared with
//! `tests/snapshots/` (`UPDATE_SNAPSHOTS=1` writes them); the interactions are checked on the
//! loop's state: pause stops sim time, a step is one control tick, a dropped box enters the
//! simulated world and the stack's obstacle layer, a run without interaction is `agv run`'s.

mod common;

use std::time::Duration;

use agv::run::RunOptions;
use agv::run::live::Live;
use agv::viewer::Viewer;
use agv::viewer::session::Snapshot;
use egui_kittest::{Harness, SnapshotOptions, kittest::Queryable};

const WAIT: Duration = Duration::from_secs(240);

fn viewer(world: &str, seed: u64) -> Viewer {
    let root = common::root();
    let v = Viewer::new(
        &eframe::egui::Context::default(),
        &root.join("worlds").join(format!("{world}.toml")),
        &root.join("robot/agv.toml"),
        seed,
        &root.join("worlds"),
    )
    .expect("the viewer starts");
    // The loop thread sets its run up (renderer, stack) before its first snapshot.
    assert!(v.session().wait_for_tick(0, WAIT), "the loop never started");
    v
}

fn whole(v: Viewer) -> Harness<'static, Viewer> {
    Harness::builder()
        .with_size([1500.0, 950.0])
        .wgpu()
        .build_ui_state(|ui, v: &mut Viewer| v.show(ui), v)
}

fn snap(h: &Harness<'_, Viewer>) -> Snapshot {
    h.state()
        .session()
        .snapshot()
        .expect("a snapshot")
        .as_ref()
        .clone()
}

/// Step the harness until the snapshot satisfies `ok` (the loop thread acts on a command in its
/// own time); the last snapshot.
fn until(h: &mut Harness<'_, Viewer>, what: &str, ok: impl Fn(&Snapshot) -> bool) -> Snapshot {
    let t0 = std::time::Instant::now();
    loop {
        h.run_steps(1);
        let s = snap(h);
        if ok(&s) {
            return s;
        }
        assert!(t0.elapsed() < WAIT, "never: {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Step the harness until the loop has run `tick` ticks and the window has drawn them.
fn until_tick(h: &mut Harness<'_, Viewer>, tick: u64) {
    // A click acts on the window's next frames.
    h.run_steps(2);
    assert!(
        h.state().session().wait_for_tick(tick, WAIT),
        "the loop did not reach tick {tick}"
    );
    h.run_steps(2);
}

#[test]
fn a_run_in_the_viewer_is_the_run_agv_run_makes() {
    // Live is what the viewer's loop thread drives, tick by tick; without interaction it must
    // give agv run's trajectory bit for bit.
    let world = common::world("pallet_in_aisle");
    let robot = common::robot();
    let opts = RunOptions {
        seed: 2,
        max_time: Some(8.0),
        ..RunOptions::default()
    };
    let report = agv::run::run(&world, &robot, &opts).expect("run");
    let mut live = Live::new(&world, &robot, &opts).expect("live");
    while live.trajectory().len() < report.trajectory.len() {
        live.tick().expect("tick");
    }
    assert!(report.trajectory.len() > 100);
    for (a, b) in report.trajectory.iter().zip(live.trajectory()) {
        assert_eq!(a, b, "the live run left agv run's trajectory");
    }
}

#[test]
fn the_viewers_loop_thread_with_its_settings_drives_agv_runs_run() {
    // What the window starts: its settings' options, the loop thread, played flat out.
    let root = common::root();
    let (world, robot) = (common::world("pallet_in_aisle"), common::robot());
    let settings = agv::viewer::Settings {
        world: root.join("worlds/pallet_in_aisle.toml"),
        seed: 2,
        detector: None,
        sources: None,
        flow: robot.perception.flow,
        perception: true,
    };
    let session = agv::viewer::session::Session::start(
        world.clone(),
        robot.clone(),
        settings.options(&robot),
        Box::new(|| {}),
    );
    session.send(agv::viewer::session::Command::Speed(None));
    session.send(agv::viewer::session::Command::Play);
    let opts = RunOptions {
        seed: 2,
        max_time: Some(6.0),
        ..RunOptions::default()
    };
    let report = agv::run::run(&world, &robot, &opts).expect("run");
    let n = report.trajectory.len();
    assert!(session.wait_for_tick(n as u64, WAIT));
    session.send(agv::viewer::session::Command::Pause);
    let rows = session.take_rows();
    assert!(rows.len() >= n, "{} rows for {n} ticks", rows.len());
    for (a, b) in report.trajectory.iter().zip(&rows) {
        assert_eq!((a.t, a.truth, a.estimate), (b.time, b.truth, b.estimate));
    }
}

#[test]
fn pause_stops_sim_time_and_step_advances_one_tick() {
    let mut h = whole(viewer("aisle_loop", 0));
    h.run_steps(2);
    assert_eq!(snap(&h).tick, 0, "the viewer starts paused");
    h.get_by_label("Step").click();
    until_tick(&mut h, 1);
    let s = snap(&h);
    assert_eq!(s.tick, 1);
    // 1 / the control rate.
    let dt = 1.0 / common::robot().control.rate_hz;
    assert!(
        (s.time - dt).abs() < 1e-9,
        "one tick is {dt} s, got {}",
        s.time
    );
    std::thread::sleep(Duration::from_millis(300));
    h.run_steps(2);
    assert_eq!(snap(&h).tick, 1, "paused after the step");

    h.state_mut().flat_out = true;
    h.get_by_label("Play").click();
    until_tick(&mut h, 10);
    h.get_by_label("Pause").click();
    h.run_steps(2);
    std::thread::sleep(Duration::from_millis(200));
    h.run_steps(2);
    let t = snap(&h).time;
    std::thread::sleep(Duration::from_millis(500));
    h.run_steps(2);
    assert_eq!(snap(&h).time, t, "sim time went on while paused");
    assert!(!h.state().session().playing());
    assert!(t >= 10.0 * dt);
}

#[test]
fn a_box_dropped_on_the_map_enters_the_world_and_the_stack_sees_it() {
    let mut v = viewer("aisle_loop", 1);
    v.flat_out = true;
    let mut h = whole(v);
    h.run_steps(2);
    h.get_by_label("Play").click();
    // Drive until the robot is on its way with a plan.
    let t0 = std::time::Instant::now();
    loop {
        h.run_steps(1);
        let s = snap(&h);
        if s.status == "driving" && s.plan.len() > 10 && s.time > 1.0 {
            break;
        }
        assert!(t0.elapsed() < WAIT, "the robot never drove: {}", s.status);
        std::thread::sleep(Duration::from_millis(20));
    }
    h.get_by_label("Pause").click();
    h.run_steps(3);
    std::thread::sleep(Duration::from_millis(200));
    h.run_steps(2);
    let s = snap(&h);
    // 2.5 m along the plan from the robot.
    let mut along = 0.0;
    let mut at = s.plan[0];
    for w in s.plan.windows(2) {
        along += (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        at = w[1];
        if along >= 2.5 {
            break;
        }
    }
    let before = s.unexpected.len();
    h.state_mut().tool = agv::viewer::Tool::DropBox;
    h.run_steps(2);
    click_map(&mut h, at);
    let s = until(&mut h, "the box is dropped", |s| {
        s.unexpected.len() > before
    });
    assert_eq!(s.unexpected.len(), before + 1, "one box");
    let b = s.unexpected.last().expect("the box");
    assert!(
        (b.center[0] - at[0]).hypot(b.center[1] - at[1]) < 0.1,
        "the box landed at {:?}, the click was at {at:?}",
        b.center
    );
    // The map never knew it: only the cameras can find it. Run on until the obstacle layer has
    // cells on it.
    h.get_by_label("Play").click();
    let t0 = std::time::Instant::now();
    let near = |s: &Snapshot| {
        s.obstacle_cells
            .iter()
            .filter(|c| (c[0] - at[0]).abs() < 0.6 && (c[1] - at[1]).abs() < 0.6)
            .count()
    };
    loop {
        h.run_steps(1);
        let s = snap(&h);
        if near(&s) >= 3 {
            break;
        }
        assert!(
            t0.elapsed() < WAIT && s.time < 60.0,
            "the stack never saw the dropped box (at {:.1} s, {} obstacle cells, none near {at:?})",
            s.time,
            s.obstacle_cells.len()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    h.get_by_label("Pause").click();
    h.run_steps(2);
}

#[test]
fn snapshots_of_the_map_the_cameras_and_the_3d_view() {
    // Deterministic content: 30 ticks stepped from the start (1.5 s: localised at rest, the
    // first frames processed), no wall times printed.
    let mut v = viewer("pallet_in_aisle", 0);
    v.show_times = false;
    let mut h = whole(v);
    h.run_steps(2);
    for k in 1..=30 {
        h.get_by_label("Step").click();
        until_tick(&mut h, k);
    }
    let opts = SnapshotOptions::new().threshold(2.0).max_failed_pixels(400);
    if let Ok(p) = std::env::var("AGV_VIEWER_SHOT") {
        // The whole window, for a look (its wall times vary: not a snapshot).
        h.run_steps(2);
        h.render().expect("render").save(p).expect("save");
    }
    let mut v = h.into_state();
    v.forget_textures();
    type Panel = fn(&mut eframe::egui::Ui, &mut Viewer);
    let panels: [(&str, [f32; 2], Panel); 3] = [
        ("viewer_map", [900.0, 520.0], |ui, v| v.map_panel(ui)),
        ("viewer_cameras", [420.0, 700.0], |ui, v| v.cameras(ui)),
        ("viewer_world_view", [520.0, 360.0], |ui, v| {
            v.world_view(ui)
        }),
    ];
    // One harness for the three, so that their snapshot results are reported together.
    let mut p = Harness::builder()
        .with_size(panels[0].1)
        .wgpu()
        .build_ui_state(
            move |ui, (v, k): &mut (Viewer, usize)| panels[*k].2(ui, v),
            (v, 0usize),
        );
    for (k, (name, size, _)) in panels.iter().enumerate() {
        p.state_mut().1 = k;
        p.set_size((*size).into());
        p.run_steps(3);
        p.snapshot_options(*name, &opts);
    }
}

#[test]
fn without_a_display_agv_view_says_so_and_exits_2() {
    let root = common::root();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_agv"))
        .current_dir(&root)
        .args(["view", "worlds/pallet_in_aisle.toml"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("agv runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains("no display") && err.contains("agv run"),
        "{err}"
    );
}

/// Xvfb on a free display: the display's name and the server.
fn xvfb() -> (String, std::process::Child) {
    use std::io::Read;
    let mut child = std::process::Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "1600x1000x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("Xvfb is missing: scripts/setup.sh installs it (Debian's xvfb)");
    let mut out = child.stdout.take().expect("stdout");
    let mut name = String::new();
    let mut b = [0u8; 1];
    while out.read(&mut b).map(|n| n == 1).unwrap_or(false) && b[0] != b'\n' {
        name.push(b[0] as char);
    }
    assert!(!name.is_empty(), "Xvfb gave no display number");
    (format!(":{}", name.trim()), child)
}

#[test]
fn a_real_window_under_xvfb_runs_the_loop_and_draws_it() {
    let (display, mut server) = xvfb();
    let shot = common::scratch("viewer_window").join("window.png");
    let root = common::root();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_agv"))
        .current_dir(&root)
        .args([
            "view",
            "worlds/pallet_in_aisle.toml",
            "--play",
            "--speed",
            "0",
        ])
        .args(["--quit-after", "15", "--screenshot"])
        .arg(&shot)
        .env("DISPLAY", &display)
        .output()
        .expect("agv runs");
    let _ = server.kill();
    let _ = server.wait();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "agv view failed: {text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // "viewer: N frames in T s (F frames/s) while the loop ran K ticks to S s of sim time"
    let line = text
        .lines()
        .find(|l| l.contains("frames/s"))
        .expect("the frame rate line");
    let num = |before: &str| -> f64 {
        let i = line.find(before).expect(before);
        line[..i]
            .split_whitespace()
            .last()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(num(" frames in") >= 5.0, "{line}");
    assert!(num(" ticks") >= 20.0, "the loop hardly ran: {line}");
    let img = image::open(&shot).expect("the screenshot").to_rgb8();
    assert_eq!((img.width(), img.height()), (1500, 950));
    // Not blank: many colours, and the gray levels spread.
    let mut colours = std::collections::HashSet::new();
    let (mut sum, mut sq) = (0.0f64, 0.0f64);
    for p in img.pixels() {
        colours.insert(p.0);
        let y = (p.0[0] as f64 + p.0[1] as f64 + p.0[2] as f64) / 3.0;
        sum += y;
        sq += y * y;
    }
    let n = (img.width() * img.height()) as f64;
    let sd = (sq / n - (sum / n).powi(2)).sqrt();
    assert!(colours.len() > 500, "{} colours", colours.len());
    assert!(sd > 20.0, "gray levels spread {sd:.1}");
    // The cameras' panel shows the rendered images: the right third is not flat.
    let (w, h) = (img.width(), img.height());
    let cam: Vec<f64> = (h / 10..h / 2)
        .flat_map(|y| (w * 3 / 4..w - 20).map(move |x| (x, y)))
        .map(|(x, y)| img.get_pixel(x, y).0[1] as f64)
        .collect();
    let m = cam.iter().sum::<f64>() / cam.len() as f64;
    let sd_cam = (cam.iter().map(|v| (v - m).powi(2)).sum::<f64>() / cam.len() as f64).sqrt();
    assert!(sd_cam > 15.0, "the cameras' panel is flat ({sd_cam:.1})");
}

/// Click the map at a world point with the current tool.
fn click_map(h: &mut Harness<'_, Viewer>, at: [f64; 2]) {
    let p = h.state().map_to_screen(at).expect("the map was drawn");
    h.hover_at(p);
    h.run_steps(1);
    for pressed in [true, false] {
        h.event(eframe::egui::Event::PointerButton {
            pos: p,
            button: eframe::egui::PointerButton::Primary,
            pressed,
            modifiers: Default::default(),
        });
        h.run_steps(1);
    }
    h.run_steps(2);
    std::thread::sleep(Duration::from_millis(200));
    h.run_steps(2);
}

#[test]
fn a_goal_set_on_the_map_is_driven_to_and_one_inside_a_rack_is_refused() {
    let mut v = viewer("aisle_loop", 2);
    v.flat_out = true;
    v.tool = agv::viewer::Tool::SetGoal;
    let mut h = whole(v);
    h.run_steps(2);
    // Inside the central racks (x 6..16, y 6..8): refused, with the reason in the panel.
    click_map(&mut h, [11.0, 7.0]);
    let s = snap(&h);
    assert_eq!(
        s.waypoints.len(),
        4,
        "the mission changed: {:?}",
        s.waypoints
    );
    let t0 = std::time::Instant::now();
    while h
        .query_by_label_contains("inside or against something on the factory map")
        .is_none()
    {
        assert!(t0.elapsed() < WAIT, "no refusal shown");
        std::thread::sleep(Duration::from_millis(10));
        h.run_steps(1);
    }
    // Back along the start aisle, 3 m short of the first waypoint: the robot goes there.
    let goal = [15.0, 3.75];
    click_map(&mut h, goal);
    let wp = until(&mut h, "the goal is set", |s| s.waypoints.len() == 1).waypoints;
    assert_eq!(wp.len(), 1);
    // The click's screen point (f32 pixels), back to metres.
    assert!(
        (wp[0][0] - goal[0]).hypot(wp[0][1] - goal[1]) < 1e-3,
        "{wp:?}"
    );
    h.get_by_label("Play").click();
    let t0 = std::time::Instant::now();
    loop {
        h.run_steps(1);
        let s = snap(&h);
        if s.settled {
            assert_eq!(s.status, "reached");
            assert!(s.truth.distance_to(goal) <= 0.25, "{:?}", s.truth);
            assert_eq!(s.collisions, 0);
            break;
        }
        assert!(
            t0.elapsed() < WAIT && s.time < 40.0,
            "not at the new goal by {:.1} s: {} at {:?}",
            s.time,
            s.status,
            s.truth
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
