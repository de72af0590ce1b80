//! Malformed world and robot files: each must give a clear error naming the file, the place and
//! the field, never a panic; the CLI must exit non-zero with that message.

mod common;

use std::path::Path;
use std::process::Command;

use agv::robot::Robot;
use agv::world::World;

const GOOD_WORLD: &str = r#"name = "t"
[floor]
min = [0.0, 0.0]
max = [10.0, 8.0]
[[factory.walls]]
from = [0.0, 0.0]
to = [10.0, 0.0]
[[factory.boxes]]
kind = "rack"
center = [5.0, 5.0]
size = [2.0, 1.0, 2.0]
[[factory.targets]]
id = 1
position = [0.1, 4.0]
height = 1.5
[start]
pose = [2.0, 2.0, 0.0]
[mission]
waypoints = [[8.0, 2.0]]
[expect]
outcome = "reached"
within_s = 30.0
"#;

/// (what is wrong, replace this, with this, the error must mention these, line expected)
/// (what is wrong, replace this, with this, the error must mention these, line expected)
type WorldCase = (
    &'static str,
    &'static str,
    &'static str,
    &'static [&'static str],
    Option<usize>,
);

const WORLD_CASES: &[WorldCase] = &[
    (
        "unknown key",
        "height = 1.5",
        "height = 1.5\ncolour = \"red\"",
        &["colour", "factory.targets[0]"],
        Some(16),
    ),
    (
        "misspelt table",
        "[mission]",
        "[misison]",
        &["misison"],
        Some(18),
    ),
    (
        "wrong type",
        "within_s = 30.0",
        "within_s = \"soon\"",
        &["expect.within_s"],
        Some(22),
    ),
    (
        "negative size",
        "size = [2.0, 1.0, 2.0]",
        "size = [2.0, -1.0, 2.0]",
        &["factory.boxes[0].size", "positive"],
        Some(11),
    ),
    (
        "unknown kind",
        "kind = \"rack\"",
        "kind = \"shelf\"",
        &["shelf", "factory.boxes[0].kind"],
        Some(9),
    ),
    (
        "duplicate target id",
        "[start]",
        "[[factory.targets]]\nid = 1\nposition = [9.9, 4.0]\nheight = 1.5\n[start]",
        &["used twice", "factory.targets[1].id"],
        Some(17),
    ),
    (
        "box outside floor",
        "center = [5.0, 5.0]",
        "center = [50.0, 5.0]",
        &["factory.boxes[0].center", "outside the floor"],
        Some(10),
    ),
    (
        "start inside rack",
        "pose = [2.0, 2.0, 0.0]",
        "pose = [5.0, 5.0, 0.0]",
        &["start.pose", "inside a rack"],
        Some(17),
    ),
    (
        "empty waypoints",
        "waypoints = [[8.0, 2.0]]",
        "waypoints = []",
        &["mission.waypoints", "at least one"],
        Some(19),
    ),
    (
        "floor inverted",
        "max = [10.0, 8.0]",
        "max = [-10.0, 8.0]",
        &["floor.max"],
        Some(4),
    ),
    (
        "zero-length wall",
        "to = [10.0, 0.0]",
        "to = [0.0, 0.0]",
        &["factory.walls[0].to"],
        Some(7),
    ),
    (
        "missing expect",
        "[expect]\noutcome = \"reached\"\nwithin_s = 30.0\n",
        "",
        &["expect"],
        None,
    ),
    (
        "bad outcome",
        "outcome = \"reached\"",
        "outcome = \"maybe\"",
        &["maybe", "expect.outcome"],
        Some(21),
    ),
    (
        "unknown material",
        "size = [2.0, 1.0, 2.0]",
        "size = [2.0, 1.0, 2.0]\nmaterial = \"gold\"",
        &["gold", "factory.boxes[0].material"],
        Some(12),
    ),
    (
        "not toml",
        "name = \"t\"",
        "name = \"t",
        &["t.toml"],
        Some(1),
    ),
    (
        "physics rate absurd",
        "[floor]",
        "[sim]\nstep_hz = 5.0\n[floor]",
        &["sim.step_hz"],
        Some(3),
    ),
    (
        "deadline negative",
        "within_s = 30.0",
        "within_s = -1.0",
        &["expect.within_s"],
        Some(22),
    ),
    (
        "waypoint off floor",
        "waypoints = [[8.0, 2.0]]",
        "waypoints = [[80.0, 2.0]]",
        &["mission.waypoints", "outside the floor"],
        Some(19),
    ),
    (
        "mover with one point",
        "[start]",
        "[[unexpected.movers]]\nkind = \"trolley\"\nsize = [1.0, 1.0, 1.0]\npath = [[3.0, 3.0]]\nspeed = 0.5\n[start]",
        &["unexpected.movers[0].path", "two points"],
        Some(19),
    ),
    (
        "mover waits not one per point",
        "[start]",
        "[[unexpected.movers]]\nkind = \"trolley\"\nsize = [1.0, 1.0, 1.0]\npath = [[3.0, 3.0], [5.0, 3.0]]\nwait_s = [1.0]\nspeed = 0.5\n[start]",
        &[
            "unexpected.movers[0].wait_s",
            "one wait per path point",
            "1 given for 2",
        ],
        Some(20),
    ),
    (
        "mover with a negative wait",
        "[start]",
        "[[unexpected.movers]]\nkind = \"person\"\npath = [[3.0, 3.0], [5.0, 3.0]]\nwait_s = [0.0, -2.0]\nspeed = 1.2\n[start]",
        &["unexpected.movers[0].wait_s", ">= 0 seconds", "-2"],
        Some(19),
    ),
    (
        "trolley mover without a size",
        "[start]",
        "[[unexpected.movers]]\nkind = \"trolley\"\npath = [[3.0, 3.0], [5.0, 3.0]]\nspeed = 0.5\n[start]",
        &["unexpected.movers[0].size", "trolley mover needs"],
        None,
    ),
    (
        "unknown corner detector",
        "within_s = 30.0",
        "within_s = 30.0\n[perception]\ndetector = \"moravec\"",
        &["perception.detector", "moravec", "wang-brady", "susan"],
        Some(24),
    ),
    (
        "unknown obstacle source",
        "within_s = 30.0",
        "within_s = 30.0\n[perception]\nobstacle_sources = \"lidar\"",
        &[
            "perception.obstacle_sources",
            "lidar",
            "stereo, droid, observables, both",
        ],
        Some(24),
    ),
    (
        "a layout that does not fit",
        "[start]",
        "[factory.layout]\nseed = 1\ncount = 500\nsize = [0.5, 1.0]\n[start]",
        &[
            "factory.layout.count",
            "of 500 boxes fit",
            "fewer or smaller",
        ],
        None,
    ),
    (
        "a layout's sizes the wrong way round",
        "[start]",
        "[factory.layout]\nseed = 1\ncount = 5\nsize = [3.0, 1.0]\n[start]",
        &["factory.layout.size", "smallest <= largest"],
        None,
    ),
    (
        "unknown footprint model",
        "within_s = 30.0",
        "within_s = 30.0\n[navigation]\nfootprint = \"square\"",
        &["navigation.footprint", "square", "\"rectangle\""],
        Some(24),
    ),
];

#[test]
fn malformed_worlds_give_located_errors() {
    assert!(
        World::from_str(GOOD_WORLD, Path::new("t.toml")).is_ok(),
        "the base world must be valid"
    );
    for (what, from, to, needles, line) in WORLD_CASES {
        assert!(
            GOOD_WORLD.contains(from),
            "{what}: pattern not in the base world"
        );
        let text = GOOD_WORLD.replacen(from, to, 1);
        let err = match World::from_str(&text, Path::new("t.toml")) {
            Ok(_) => panic!("{what}: accepted"),
            Err(e) => e,
        };
        let msg = err.to_string();
        assert!(
            msg.starts_with("t.toml"),
            "{what}: the message must start with the file: {msg}"
        );
        for n in *needles {
            assert!(msg.contains(n), "{what}: `{n}` missing from: {msg}");
        }
        if let Some(l) = line {
            assert_eq!(
                err.line.map(|x| x.0),
                Some(*l),
                "{what}: wrong line in: {msg}"
            );
        }
    }
}

fn robot_dir(name: &str, toml_edit: (&str, &str), urdf_edit: (&str, &str)) -> std::path::PathBuf {
    let dir = common::scratch(&format!("robot-{name}"));
    let root = common::root().join("robot");
    let toml = std::fs::read_to_string(root.join("agv.toml")).expect("toml");
    let urdf = std::fs::read_to_string(root.join("agv.urdf")).expect("urdf");
    assert!(
        toml.contains(toml_edit.0) && urdf.contains(urdf_edit.0),
        "{name}: pattern missing"
    );
    std::fs::write(
        dir.join("agv.toml"),
        toml.replacen(toml_edit.0, toml_edit.1, 1),
    )
    .expect("write");
    std::fs::write(
        dir.join("agv.urdf"),
        urdf.replacen(urdf_edit.0, urdf_edit.1, 1),
    )
    .expect("write");
    dir.join("agv.toml")
}

#[test]
fn malformed_robots_give_located_errors() {
    let none = ("urdf", "urdf");
    let unone = ("<robot", "<robot");
    // (name, toml edit, urdf edit, file the error names, must mention)
    type Edit = (&'static str, &'static str);
    let cases: &[(&str, Edit, Edit, &str, &[&str])] = &[
        (
            "missing wheel joint",
            (
                "left_wheel_joint = \"left_wheel_joint\"",
                "left_wheel_joint = \"lw\"",
            ),
            unone,
            "agv.toml",
            &["drive.left_wheel_joint", "lw"],
        ),
        (
            "wheel not continuous",
            none,
            (
                "name=\"left_wheel_joint\" type=\"continuous\"",
                "name=\"left_wheel_joint\" type=\"fixed\"",
            ),
            "agv.urdf",
            &["continuous"],
        ),
        (
            "no mass",
            none,
            ("<mass value=\"150\"/>", "<mass value=\"0\"/>"),
            "agv.urdf",
            &["base_link", "mass"],
        ),
        (
            "missing camera link",
            ("left_link = \"left_camera\"", "left_link = \"eye\""),
            unone,
            "agv.toml",
            &["cameras.left_link", "eye"],
        ),
        (
            "unknown corner detector",
            ("detector = \"harris\"", "detector = \"moravec\""),
            unone,
            "agv.toml",
            &["perception.detector", "moravec", "harris"],
        ),
        (
            "negative stop zone",
            ("stop_ahead = 0.3", "stop_ahead = -0.3"),
            unone,
            "agv.toml",
            &["safety.stop_ahead", "must be in [0, 3]", "-0.3"],
        ),
        (
            "slowdown zone inside the stop zone",
            ("slowdown_ahead = 0.8", "slowdown_ahead = 0.1"),
            unone,
            "agv.toml",
            &["safety.slowdown_ahead", "at least as far as the stop zone"],
        ),
        (
            "self-calibration that forgets at once",
            ("memory_frames = 100.0", "memory_frames = 0.5"),
            unone,
            "agv.toml",
            &[
                "rectification.memory_frames",
                "must be in [1, 100000]",
                "0.5",
            ],
        ),
        (
            "unknown footprint model",
            ("footprint = \"rectangle\"", "footprint = \"oval\""),
            unone,
            "agv.toml",
            &["planner.footprint", "oval", "\"circle\""],
        ),
        (
            "a negative inflation cost",
            ("cost_scale = 15.0", "cost_scale = -1.0"),
            unone,
            "agv.toml",
            &["planner.cost_scale", "must be in [0, 250]", "-1"],
        ),
        (
            "negative shadow depth",
            ("obstacle_shadow = 1.0", "obstacle_shadow = -0.5"),
            unone,
            "agv.toml",
            &["perception.obstacle_shadow", "must be in [0, 5]", "-0.5"],
        ),
        (
            "negative object margin",
            ("object_margin = 0.2", "object_margin = -1.0"),
            unone,
            "agv.toml",
            &["safety.object_margin", "must be in"],
        ),
        (
            "negative staleness",
            ("stale_s = 2.0", "stale_s = -1.0"),
            unone,
            "agv.toml",
            &["recovery.stale_s", "must be in [0, 600]"],
        ),
        (
            "a yield that looks no time ahead",
            (
                "horizon_s = 3.0              # how far",
                "horizon_s = 0.0              # how far",
            ),
            unone,
            "agv.toml",
            &["yielding.horizon_s", "must be in [0.1, 30]"],
        ),
        (
            "head-on wider than across",
            ("head_on_deg = 45.0", "head_on_deg = 120.0"),
            unone,
            "agv.toml",
            &["yielding.head_on_deg", "must be in [0, 90]", "120"],
        ),
        (
            "impossible disparity range",
            ("max_disparity = 160.0", "max_disparity = -3.0"),
            unone,
            "agv.toml",
            &["perception.max_disparity"],
        ),
        (
            "unknown key",
            ("rate_hz = 20.0", "rate_hz = 20.0\nturbo = true"),
            unone,
            "agv.toml",
            &["turbo"],
        ),
        (
            "speed beyond wheels",
            ("max_speed = 1.0", "max_speed = 5.0"),
            unone,
            "agv.toml",
            &["control.max_speed"],
        ),
        (
            "not xml",
            none,
            ("<robot name=\"agv\">", "<robot name=\"agv\""),
            "agv.urdf",
            &["URDF"],
        ),
        (
            "unrectified cameras",
            none,
            (
                "<origin xyz=\"0.06 -0.15 0.85\" rpy=\"0 0.2 0\"/>",
                "<origin xyz=\"0.06 -0.15 0.85\" rpy=\"0 0.25 0\"/>",
            ),
            "agv.toml",
            &["rectified"],
        ),
        (
            "dangling joint",
            none,
            ("<child link=\"ir_scanner\"/>", "<child link=\"lidar\"/>"),
            "agv.urdf",
            &["lidar"],
        ),
        (
            "bad dropout",
            ("dropout = 0.02", "dropout = 1.5"),
            unone,
            "agv.toml",
            &["localiser.dropout"],
        ),
        (
            "unknown flow method",
            ("flow = \"wave\"", "flow = \"lucas\""),
            unone,
            "agv.toml",
            &["perception.flow", "lucas", "gong-brady", "off"],
        ),
        (
            "unknown obstacle source",
            (
                "obstacle_sources = \"both\"",
                "obstacle_sources = \"sonar\"",
            ),
            unone,
            "agv.toml",
            &[
                "perception.obstacle_sources",
                "sonar",
                "stereo, droid, observables, both",
            ],
        ),
    ];
    for (name, t, u, file, needles) in cases {
        let p = robot_dir(&name.replace(' ', "-"), *t, *u);
        let msg = match Robot::load(&p) {
            Ok(_) => panic!("{name}: accepted"),
            Err(e) => e.to_string(),
        };
        assert!(
            msg.contains(file),
            "{name}: the error must name {file}: {msg}"
        );
        for n in *needles {
            assert!(msg.contains(n), "{name}: `{n}` missing from: {msg}");
        }
    }
}

#[test]
fn cli_reports_bad_files_and_exits_non_zero() {
    let dir = common::scratch("cli-bad");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        GOOD_WORLD.replacen("size = [2.0, 1.0, 2.0]", "size = [2.0, 0.0, 2.0]", 1),
    )
    .expect("write");
    for args in [vec!["check"], vec!["run"], vec!["view"]] {
        let out = Command::new(env!("CARGO_BIN_EXE_agv"))
            .args(&args)
            .arg(&bad)
            .output()
            .expect("agv runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("bad.toml:11:1") && err.contains("factory.boxes[0].size"),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_agv"))
        .args(["run", "--detector", "moravec", "--blind"])
        .output()
        .expect("agv runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--detector") && err.contains("moravec") && err.contains("susan"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_agv"))
        .args(["run", "--obstacle-sources", "lidar", "--blind"])
        .output()
        .expect("agv runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--obstacle-sources") && err.contains("lidar") && err.contains("both"),
        "{err}"
    );
    // `--record none` is the sweep's "no recordings"; `agv run` would write a file "none".
    let out = Command::new(env!("CARGO_BIN_EXE_agv"))
        .args(["run", "--record", "none", "--blind"])
        .current_dir(&dir)
        .output()
        .expect("agv runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--record none") && err.contains(".rrd") && !dir.join("none").exists(),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_agv"))
        .args(["run", "--perception", "maybe"])
        .output()
        .expect("agv runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--perception") && err.contains("on or off"),
        "{err}"
    );
    for (flag, value) in [("--quit-after", "0"), ("--speed", "NaN")] {
        let out = Command::new(env!("CARGO_BIN_EXE_agv"))
            .args(["view", "--play", flag, value])
            .env_remove("DISPLAY")
            .output()
            .expect("agv runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(err.contains(flag), "{flag} {value}: {err}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_agv"))
        .args(["run", "/nonexistent/w.toml"])
        .output()
        .expect("agv runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/w.toml"));
    // Every shipped world passes `agv check`.
    let out = Command::new(env!("CARGO_BIN_EXE_agv"))
        .arg("check")
        .args(common::world_files())
        .output()
        .expect("agv runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn corners_on_a_file_that_is_not_an_image_is_a_clear_error() {
    let dir = common::scratch("corners-bad");
    let p = dir.join("not_an_image.png");
    std::fs::write(&p, b"this is text").expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_agv"))
        .arg("corners")
        .arg(&p)
        .output()
        .expect("agv runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("not_an_image.png") && err.contains("cannot read the image"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_agv"))
        .args(["corners", "--detector", "moravec"])
        .arg(&p)
        .output()
        .expect("agv runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--detector") && err.contains("unknown corner detector `moravec`"),
        "{err}"
    );
}

/// `agv ARGS`: its exit code and standard error.
fn agv(args: &[&std::ffi::OsStr]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_agv"))
        .args(args)
        .output()
        .expect("agv runs");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// `agv ARGS`, which must succeed, ending in `--json FILE`: the JSON it wrote there.
fn agv_json(args: &[&std::ffi::OsStr]) -> serde_json::Value {
    let (code, err) = agv(args);
    assert_eq!(code, Some(0), "{err}");
    let file = args.last().expect("--json FILE last");
    serde_json::from_str(&std::fs::read_to_string(file).expect("the JSON file")).expect("parses")
}

#[test]
fn stereo_on_a_bad_pair_is_a_clear_error() {
    let dir = common::scratch("stereo-bad");
    let small = dir.join("small.png");
    image::GrayImage::new(32, 24).save(&small).expect("png");
    let big = dir.join("big.png");
    image::GrayImage::new(64, 48).save(&big).expect("png");
    let text = dir.join("text.png");
    std::fs::write(&text, b"not a png").expect("write");
    let run = |args: &[&std::ffi::OsStr]| {
        let mut all = vec![std::ffi::OsStr::new("stereo")];
        all.extend_from_slice(args);
        agv(&all)
    };
    let (code, err) = run(&[small.as_os_str(), big.as_os_str()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("small.png is 32x24 but") && err.contains("one size"),
        "{err}"
    );
    let (code, err) = run(&[small.as_os_str(), text.as_os_str()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("text.png") && err.contains("cannot read the image"),
        "{err}"
    );
    let (code, err) = run(&[
        small.as_os_str(),
        small.as_os_str(),
        "--max-disparity".as_ref(),
        "0".as_ref(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("max_disparity"), "{err}");
}

#[test]
fn flow_and_track_on_bad_inputs_are_clear_errors() {
    let dir = common::scratch("flow-bad");
    let small = dir.join("small.png");
    image::GrayImage::new(32, 24).save(&small).expect("png");
    let big = dir.join("big.png");
    image::GrayImage::new(64, 48).save(&big).expect("png");
    let text = dir.join("text.png");
    std::fs::write(&text, b"not a png").expect("write");
    let pts = dir.join("points.json");
    std::fs::write(&pts, r#"{"points": [[10, 12], [20.5, 8]]}"#).expect("write");
    let bad_pts = dir.join("bad_points.json");
    std::fs::write(&bad_pts, "{\"points\": [[10, 12],\n [\"x\", 8]]}").expect("write");
    let not_json = dir.join("not.json");
    std::fs::write(&not_json, "{\"points\": [[10, 12]\n").expect("write");
    let run = agv;
    let os = |s: &'static str| std::ffi::OsStr::new(s);
    for cmd in ["flow", "track"] {
        let extra: &[&std::ffi::OsStr] = if cmd == "track" {
            &[os("--points"), pts.as_os_str()]
        } else {
            &[]
        };
        let mut args = vec![os(cmd), small.as_os_str(), big.as_os_str()];
        args.extend_from_slice(extra);
        let (code, err) = run(&args);
        assert_eq!(code, Some(2), "{cmd}: {err}");
        assert!(
            err.contains("small.png is 32x24 but") && err.contains("of one size"),
            "{cmd}: {err}"
        );
        let mut args = vec![os(cmd), small.as_os_str(), text.as_os_str()];
        args.extend_from_slice(extra);
        let (code, err) = run(&args);
        assert_eq!(code, Some(2), "{cmd}: {err}");
        assert!(
            err.contains("text.png") && err.contains("cannot read the image"),
            "{cmd}: {err}"
        );
    }
    // A sequence's later frames: each must be the first one's size and readable.
    for (then, want) in [(&big, "of one size"), (&text, "cannot read the image")] {
        let (code, err) = run(&[
            os("flow"),
            small.as_os_str(),
            small.as_os_str(),
            os("--then"),
            small.as_os_str(),
            then.as_os_str(),
        ]);
        assert_eq!(code, Some(2), "--then: {err}");
        let name = then
            .file_name()
            .expect("a name")
            .to_string_lossy()
            .into_owned();
        assert!(err.contains(&name) && err.contains(want), "--then: {err}");
    }
    let (code, err) = run(&[
        os("flow"),
        small.as_os_str(),
        small.as_os_str(),
        os("--method"),
        os("horn-schunck"),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("--method") && err.contains("horn-schunck") && err.contains("gong-brady"),
        "{err}"
    );
    let (code, err) = run(&[
        os("flow"),
        small.as_os_str(),
        small.as_os_str(),
        os("--draw"),
        dir.join("d.png").as_os_str(),
        os("--scale=-1"),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--scale"), "{err}");
    let (code, err) = run(&[
        os("track"),
        small.as_os_str(),
        small.as_os_str(),
        os("--points"),
        bad_pts.as_os_str(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("bad_points.json") && err.contains("point 1"),
        "{err}"
    );
    let (code, err) = run(&[
        os("track"),
        small.as_os_str(),
        small.as_os_str(),
        os("--points"),
        not_json.as_os_str(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("not.json:") && err.contains("not JSON"),
        "{err}"
    );
    let (code, err) = run(&[
        os("track"),
        small.as_os_str(),
        small.as_os_str(),
        os("--points"),
        pts.as_os_str(),
        os("--window"),
        os("20"),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--window 20") && err.contains("odd"), "{err}");
    let (code, err) = run(&[os("run"), os("--flow"), os("fast")]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--flow") && err.contains("fast"), "{err}");
}

/// A pair that works: `agv flow` and `agv track` write what they promise.
#[test]
fn flow_and_track_write_their_json() {
    let dir = common::scratch("flow-ok");
    // A bright square on a dark ground (4 x 4 samples a pixel), moved by (1, 0.5) px.
    let frame = |dx: f32, dy: f32| {
        image::GrayImage::from_fn(96, 80, |x, y| {
            let mut acc = 0.0;
            for k in 0..16 {
                let sx = x as f32 - 0.375 + 0.25 * (k % 4) as f32 - dx;
                let sy = y as f32 - 0.375 + 0.25 * (k / 4) as f32 - dy;
                let inside = (30.0..=62.0).contains(&sx) && (24.0..=52.0).contains(&sy);
                acc += if inside { 200.0 } else { 50.0 };
            }
            image::Luma([(acc / 16.0) as u8])
        })
    };
    let (a, b) = (dir.join("a.png"), dir.join("b.png"));
    frame(0.0, 0.0).save(&a).expect("png");
    frame(1.0, 0.5).save(&b).expect("png");
    let doc = agv_json(&[
        "flow".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
        "--json".as_ref(),
        dir.join("flow.json").as_os_str(),
    ]);
    let corners = doc["corners"].as_array().expect("corners");
    let edges = doc["edges"].as_array().expect("edges");
    assert!(corners.len() >= 4, "{} corners", corners.len());
    assert!(edges.len() >= 80, "{} edgels", edges.len());
    for c in corners {
        let (u, v) = (c[2].as_f64().expect("u"), c[3].as_f64().expect("v"));
        assert!((u - 1.0).hypot(v - 0.5) < 0.15, "corner flow ({u}, {v})");
    }
    // [x, y, u, v, nx, ny, normal, source]: (u, v) null exactly where the source is "none".
    let mut errs: Vec<f64> = edges
        .iter()
        .filter_map(|e| {
            assert_eq!(e.as_array().expect("row").len(), 8);
            let source = e[7].as_str().expect("source");
            assert!(["contour", "neighbours", "normal-only", "none"].contains(&source));
            assert_eq!(e[2].is_null(), source == "none", "{e}");
            Some((e[2].as_f64()? - 1.0).hypot(e[3].as_f64()? - 0.5))
        })
        .collect();
    assert!(
        errs.len() * 10 >= edges.len() * 8,
        "{} of {} edgels with a flow",
        errs.len(),
        edges.len()
    );
    errs.sort_by(f64::total_cmp);
    assert!(
        errs[errs.len() / 2] < 0.15,
        "edge flow median {}",
        errs[errs.len() / 2]
    );
    let pts = dir.join("pts.json");
    std::fs::write(&pts, r#"{"points": [[30, 24], [62, 52], [5, 5]]}"#).expect("write");
    let doc = agv_json(&[
        "track".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
        "--points".as_ref(),
        pts.as_os_str(),
        "--json".as_ref(),
        dir.join("track.json").as_os_str(),
    ]);
    let tracks = doc["tracks"].as_array().expect("tracks");
    assert_eq!(tracks.len(), 3);
    for t in &tracks[..2] {
        let (u, v) = (t[2].as_f64().expect("u"), t[3].as_f64().expect("v"));
        assert!((u - 1.0).hypot(v - 0.5) < 0.1, "track ({u}, {v})");
    }
    // The flat corner of the ground has no texture to track.
    assert!(tracks[2].is_null(), "{}", tracks[2]);
}

/// A folder in the layout `agv render` writes, made by hand: a textured plane 5 m in front of a
/// camera (f = 100 px) that slides 5 cm to the right a frame, so the image moves 1 px a frame
/// to the left. `agv droid` puts the points it tracks on the plane; and a malformed folder is a
/// clear error naming the file, the frame and the field.
#[test]
fn droid_on_a_folder_finds_a_plane_and_reports_bad_folders() {
    let dir = common::scratch("droid-folder");
    let (w, h) = (160u32, 120u32);
    let texture = |x: i64, y: i64| {
        let (i, j) = (x.div_euclid(8), y.div_euclid(8));
        let v = (i.wrapping_mul(73856093) ^ j.wrapping_mul(19349663)).rem_euclid(97);
        (40 + 2 * v) as u8
    };
    let mut frames = Vec::new();
    for n in 0..16i64 {
        let img =
            image::GrayImage::from_fn(w, h, |x, y| image::Luma([texture(x as i64 + n, y as i64)]));
        let name = format!("left_{n:04}.png");
        img.save(dir.join(&name)).expect("write");
        let t = 0.05 * n as f64;
        frames.push(serde_json::json!({
            "left": name,
            "world_from_left_estimated": [[1.0, 0.0, 0.0, t], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
        }));
    }
    let doc = serde_json::json!({
        "camera": {"fx": 100.0, "fy": 100.0, "cx": 79.5, "cy": 59.5, "baseline": 0.3, "width": w, "height": h},
        "frames": frames,
    });
    let write = |d: &serde_json::Value| {
        std::fs::write(
            dir.join("frames.json"),
            serde_json::to_string_pretty(d).unwrap(),
        )
        .expect("write")
    };
    write(&doc);
    let out = dir.join("points.json");
    let pts = agv_json(&[
        "droid".as_ref(),
        dir.as_os_str(),
        "--json".as_ref(),
        out.as_os_str(),
    ]);
    let mut z: Vec<f64> = pts["points"]
        .as_array()
        .expect("points")
        .iter()
        .filter(|p| p["seen"].as_u64().unwrap_or(0) >= 10)
        .filter_map(|p| p["position"][2].as_f64())
        .collect();
    z.sort_by(f64::total_cmp);
    assert!(z.len() >= 20, "{} points seen 10 times", z.len());
    let median = z[z.len() / 2];
    println!("{} points, depth median {median:.3} m", z.len());
    assert!(
        (median - 5.0).abs() < 0.25,
        "depth median {median:.3} m, the plane is at 5 m"
    );

    // Malformed folders.
    let cases: Vec<(&str, serde_json::Value, Vec<&str>)> = vec![
        (
            "no frames",
            serde_json::json!({"camera": doc["camera"], "frames": []}),
            vec!["frames.json", "`frames` is empty"],
        ),
        (
            "no pose",
            {
                let mut d = doc.clone();
                d["frames"][3]
                    .as_object_mut()
                    .unwrap()
                    .remove("world_from_left_estimated");
                d
            },
            vec!["frames[3]", "world_from_left_estimated", "missing"],
        ),
        (
            "not rigid",
            {
                let mut d = doc.clone();
                d["frames"][2]["world_from_left_estimated"][0][0] = 2.0.into();
                d
            },
            vec![
                "frames[2].world_from_left_estimated",
                "not a rigid transform",
            ],
        ),
        (
            "bad camera",
            {
                let mut d = doc.clone();
                d["camera"]["width"] = 100.5.into();
                d
            },
            vec!["camera.width", "whole number"],
        ),
        (
            "wrong size",
            {
                let mut d = doc.clone();
                d["camera"]["width"] = 200.into();
                d
            },
            vec!["left_0000.png", "160x120", "200x120"],
        ),
    ];
    for (what, d, needles) in cases {
        write(&d);
        let (code, err) = agv(&["droid".as_ref(), dir.as_os_str()]);
        assert_eq!(code, Some(2), "{what}: {err}");
        for n in needles {
            assert!(err.contains(n), "{what}: `{n}` missing from: {err}");
        }
    }
    std::fs::write(dir.join("frames.json"), "{\"camera\": {\n  \"fx\": 1,,\n}").expect("write");
    let (code, err) = agv(&["droid".as_ref(), dir.as_os_str()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("frames.json:2:") && err.contains("not valid JSON"),
        "{err}"
    );
    let (code, err) = agv(&["droid".as_ref(), dir.join("nowhere").as_os_str()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("nowhere/frames.json") && err.contains("agv render"),
        "{err}"
    );
}
