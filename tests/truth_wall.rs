//! The truth wall: the stack (`src/stack`, `src/localise`, `src/nav`, `src/perception`) may use
//! what a real robot's software has — the observation, the factory model, the mission, the
//! robot's own configuration — and nothing of the simulator's. This test reads their sources
//! and fails on any path into `sim`, `render`, `sensors`, `run`, `record` (or the viewer, the
//! sweeps, the CLI), on the world's unexpected part, and on the robot's true values.

use std::path::{Path, PathBuf};

/// Modules of the crate the stack must not reach.
const FORBIDDEN_MODULES: &[&str] = &[
    "sim", "render", "sensors", "run", "record", "viewer", "sweep", "cli",
];
/// Names in `crate::world` that hold what the robot does not know.
const FORBIDDEN_WORLD: &[&str] = &["World", "Mover", "spec", "Expectations", "ExpectedOutcome"];
/// Identifiers that name the simulator's truth wherever they come from.
const FORBIDDEN_NAMES: &[&str] = &[
    "RobotTruth",
    "Truth",
    "camera_model",
    "unexpected",
    "movers",
];

/// The source without comments (line, block and doc comments) and string literals.
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
                i += 1;
            }
            i += 2;
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' {
                    i += 1;
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else {
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
}

/// Every path that starts at `crate::` (groups `crate::{a, b::{c, d}}` expanded), as its
/// segments.
fn crate_paths(code: &str) -> Vec<Vec<String>> {
    let mut paths = Vec::new();
    let mut rest = code;
    while let Some(k) = rest.find("crate::") {
        // Skip `xcrate::` (a longer identifier).
        let before = rest[..k].chars().last();
        rest = &rest[k + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        expand(rest, Vec::new(), &mut paths);
    }
    paths
}

/// Read one path (or group of paths) from the start of `s` after `prefix`.
fn expand(s: &str, prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
    let s = s.trim_start();
    if let Some(inner) = s.strip_prefix('{') {
        // Split the group at top-level commas.
        let mut depth = 0;
        let mut start = 0;
        for (i, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' if depth == 0 => {
                    expand(&inner[start..i], prefix.clone(), out);
                    return;
                }
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    expand(&inner[start..i], prefix.clone(), out);
                    start = i + 1;
                }
                _ => {}
            }
        }
        return;
    }
    let ident: String = s
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect();
    if ident.is_empty() {
        if !prefix.is_empty() {
            out.push(prefix);
        }
        return;
    }
    let mut p = prefix;
    p.push(ident.clone());
    let after = &s[ident.len()..];
    match after.strip_prefix("::") {
        Some(more) => expand(more, p, out),
        None => out.push(p),
    }
}

/// What is wrong with one source file of the stack, if anything.
fn violations(code: &str) -> Vec<String> {
    let mut v = Vec::new();
    for p in crate_paths(code) {
        let first = p[0].as_str();
        if FORBIDDEN_MODULES.contains(&first) {
            v.push(format!("crate::{}", p.join("::")));
        }
        if first == "world"
            && p.get(1)
                .is_some_and(|s| FORBIDDEN_WORLD.contains(&s.as_str()))
        {
            v.push(format!("crate::{}", p.join("::")));
        }
        // The robot file's whole (`Robot`) holds the truth beside the model; only the model may
        // be named.
        if first == "robot" && p.get(1).is_some_and(|s| s == "Robot" || s == "truth") {
            v.push(format!("crate::{}", p.join("::")));
        }
    }
    for name in FORBIDDEN_NAMES {
        let mut rest = code;
        while let Some(k) = rest.find(name) {
            let before = rest[..k].chars().last();
            let after = rest[k + name.len()..].chars().next();
            let ident = |c: Option<char>| c.is_some_and(|c| c.is_alphanumeric() || c == '_');
            if !ident(before) && !ident(after) {
                v.push(format!("`{name}`"));
                break;
            }
            rest = &rest[k + name.len()..];
        }
    }
    v
}

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        panic!("{} is missing", dir.display());
    };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn the_stack_imports_nothing_of_the_simulator() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    for dir in ["stack", "localise", "nav", "perception"] {
        sources(&root.join(dir), &mut files);
    }
    files.push(root.join("observation.rs"));
    assert!(files.len() > 20, "found only {files:?}");
    let mut bad = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).expect("read source");
        let v = violations(&code_only(&text));
        if !v.is_empty() {
            bad.push(format!("{}: {}", f.display(), v.join(", ")));
        }
    }
    assert!(
        bad.is_empty(),
        "the stack reaches past the truth wall:\n{}",
        bad.join("\n")
    );
}

#[test]
fn the_observation_imports_nothing_of_the_crate() {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src/observation.rs");
    let code = code_only(&std::fs::read_to_string(p).expect("read"));
    assert!(crate_paths(&code).is_empty(), "{:?}", crate_paths(&code));
}

/// The checker itself: it must catch each way of writing a forbidden path, and pass the
/// allowed ones and anything in comments or strings.
#[test]
fn the_wall_check_catches_what_it_should() {
    let caught = |src: &str| !violations(&code_only(src)).is_empty();
    assert!(caught("use crate::sim::Sim;"));
    assert!(caught("use crate::{math::Pose2, sensors::StereoCapture};"));
    assert!(caught(
        "use crate::{math::{Pose2, wrap_angle}, run::{RunOptions}};"
    ));
    assert!(caught("fn f(t: &crate::sim::Truth) {}"));
    assert!(caught("use crate::world::World;"));
    assert!(caught("use crate::world::{FactoryModel, Mover};"));
    assert!(caught("let m = robot.camera_model.clone();"));
    assert!(caught("fn f(t: RobotTruth) {}"));
    assert!(caught("use crate::robot::{Robot, RobotModel};"));
    assert!(!caught("use crate::robot::{Intrinsics, RobotModel};"));
    assert!(!caught("use crate::world::{FactoryModel, Mission};"));
    assert!(!caught("use crate::observation::Observation;"));
    assert!(!caught(
        "// use crate::sim::Sim;\n/* crate::run */ let s = \"crate::record\";"
    ));
    assert!(!caught(
        "let truthy = 1; let camera_models = 2; let my_movers = 3;"
    ));
}
