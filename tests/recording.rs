//! Recordings open in rerun: every file a test writes is checked with the real rerun CLI, two runs
//! of one seed hold the same data, and a run stopped by Ctrl-C still leaves a finished file.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `agv run --seed SEED --max-time 12 --obstacle-sources both --record RRD`, to add to.
fn recorded_run(seed: u64, rrd: &std::path::Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_agv"));
    c.args(["run", "--seed", &seed.to_string(), "--max-time", "12"])
        .args(["--obstacle-sources", "both", "--record"])
        .arg(rrd);
    c
}

#[test]
fn cli_run_writes_a_verified_recording_and_trajectory() {
    let dir = common::scratch("rec");
    let rrd = dir.join("a.rrd");
    let csv = dir.join("a.csv");
    let cells = dir.join("cells.csv");
    let out = recorded_run(4, &rrd)
        .arg("--trajectory")
        .arg(&csv)
        .arg("--obstacles")
        .arg(&cells)
        .output()
        .expect("agv runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    // A 12 s cut-off cannot reach the goal, so the verdict fails (exit 1), but the files stand.
    assert_eq!(
        out.status.code(),
        Some(1),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("real-time factor"), "{stdout}");
    common::verify_recording(&rrd);
    let text = std::fs::read_to_string(&csv).expect("trajectory");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t,x_true,y_true,yaw_true,x_est,y_est,yaw_est")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().expect("number"))
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), 240, "one row per 20 Hz control tick over 12 s");
    assert!(rows.iter().all(|r| r.len() == 7));
    assert!(stdout.contains("vision     "), "{stdout}");
    assert!(stdout.contains("droid      on "), "{stdout}");
    // DROID's points, surface and drivable region are in it (rerun's own reading).
    let listing = common::rerun_print(&rrd);
    for e in [
        "world/perception/droid/points",
        "world/perception/droid/surface",
        "world/perception/droid/drivable",
        "world/robot/truth/left/droid/surface",
        // Time to contact: the groups and contours with their tau on the left image, the focus
        // of expansion, tau and the reflex's state over time.
        "world/robot/truth/left/ttc/groups",
        "world/robot/truth/left/ttc/contours",
        "world/robot/truth/left/ttc/foe",
        "metrics/ttc_dominant_s",
        "metrics/reflex_state",
        // The collision monitor's acting zone over time.
        "metrics/monitor_zone",
        // What moves: the moving corners, the objects followed, and the yielding.
        "world/robot/truth/left/moving",
        "world/perception/movers",
        "metrics/yielding",
    ] {
        assert!(listing.contains(e), "{e} is not in the recording");
    }
    let cells = std::fs::read_to_string(&cells).expect("obstacle cells");
    let mut lines = cells.lines();
    assert_eq!(lines.next(), Some("x,y,kind"));
    assert!(lines.all(|l| {
        let f: Vec<&str> = l.split(',').collect();
        f.len() == 3
            && f[..2].iter().all(|v| v.parse::<f64>().is_ok())
            && ["seen", "shadow"].contains(&f[2])
    }));

    // Same seed again: the same data.
    let rrd2 = dir.join("b.rrd");
    let st = recorded_run(4, &rrd2)
        .stdout(Stdio::null())
        .status()
        .expect("agv runs");
    assert_eq!(st.code(), Some(1));
    common::verify_recording(&rrd2);
    let (same, text) = common::recordings_equal(&rrd, &rrd2);
    assert!(same, "same seed, different recordings: {text}");
    // And another seed must differ, or the comparison proves nothing.
    let rrd3 = dir.join("c.rrd");
    recorded_run(5, &rrd3)
        .stdout(Stdio::null())
        .status()
        .expect("agv runs");
    let (same, _) = common::recordings_equal(&rrd, &rrd3);
    assert!(!same, "different seeds gave recordings rerun calls equal");
}

#[test]
fn ctrl_c_still_finishes_the_recording() {
    let dir = common::scratch("sigint");
    let rrd = dir.join("int.rrd");
    // The default loop takes well under a second of wall time: drive it 30 times round instead,
    // so there is a run to interrupt.
    let text =
        std::fs::read_to_string(common::root().join("worlds/aisle_loop.toml")).expect("world");
    let lap = "[18.0, 3.75], [18.0, 10.25], [4.0, 10.25], [4.0, 3.75]";
    let laps = vec![lap; 30].join(", ");
    let text = text
        .replacen(
            &format!("waypoints = [{lap}]"),
            &format!("waypoints = [{laps}]"),
            1,
        )
        .replacen("within_s = 120.0", "within_s = 3600.0", 1);
    assert!(text.contains("within_s = 3600.0") && text.matches("[18.0, 3.75]").count() == 30);
    let world = dir.join("long_loop.toml");
    std::fs::write(&world, text).expect("write world");
    let child = Command::new(env!("CARGO_BIN_EXE_agv"))
        .arg("run")
        .arg(&world)
        .arg("--record")
        .arg(&rrd)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("agv starts");
    // Let it get going, then interrupt as a terminal's Ctrl-C would.
    let t0 = Instant::now();
    while !rrd.exists() && t0.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let pid = child.id().to_string();
    let killed = Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .expect("kill");
    assert!(killed.success());
    let out = child.wait_with_output().expect("agv exits");
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    common::verify_recording(&rrd);
}

/// A frame sink that fails on its third frame, as a full disk would.
struct FailingSink(usize);

impl agv::run::FrameSink for FailingSink {
    fn frame(
        &mut self,
        _c: &agv::sensors::StereoCapture,
        _e: &agv::math::Pose2,
        _t: &agv::math::Pose2,
    ) -> Result<bool, agv::run::RunError> {
        self.0 += 1;
        if self.0 == 3 {
            return Err(agv::run::RunError::Config("disk full (simulated)".into()));
        }
        Ok(true)
    }
}

#[test]
fn a_run_that_fails_mid_way_keeps_its_recording_and_results() {
    let dir = common::scratch("fail");
    let rrd = dir.join("f.rrd");
    let csv = dir.join("f.csv");
    let opts = agv::run::RunOptions {
        record: Some(rrd.clone()),
        trajectory: Some(csv.clone()),
        ..agv::run::RunOptions::default()
    };
    let mut sink = FailingSink(0);
    let report = agv::run::run_with(
        &common::world("aisle_loop"),
        &common::robot(),
        &opts,
        Some(&mut sink),
    )
    .expect("the run reports, it does not vanish");
    assert!(
        report
            .failure
            .as_deref()
            .is_some_and(|f| f.contains("disk full")),
        "{:?}",
        report.failure
    );
    assert!(!report.verdict.pass);
    assert!(
        report.metrics.sim_time > 0.15 && report.metrics.sim_time < 0.5,
        "{}",
        report.metrics.sim_time
    );
    common::verify_recording(&rrd);
    let rows = std::fs::read_to_string(&csv)
        .expect("trajectory")
        .lines()
        .count();
    assert!(
        rows >= 4,
        "the trajectory so far must be on disk: {rows} lines"
    );
}
