//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use agv::robot::Robot;
use agv::world::World;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn robot() -> Robot {
    Robot::load(&Robot::default_path()).expect("the default robot loads")
}

pub fn world(name: &str) -> World {
    World::load(&root().join("worlds").join(format!("{name}.toml"))).expect("world loads")
}

pub fn world_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("worlds"))
        .expect("worlds/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    v
}

/// The rerun CLI: $AGV_RERUN, the venv scripts/setup.sh makes, or `rerun` on PATH.
pub fn rerun() -> PathBuf {
    if let Some(p) = std::env::var_os("AGV_RERUN") {
        return PathBuf::from(p);
    }
    let venv =
        PathBuf::from(std::env::var_os("AGV_VENV").unwrap_or_else(|| "/var/tmp/agv-venv".into()))
            .join("bin/rerun");
    if venv.exists() {
        return venv;
    }
    PathBuf::from("rerun")
}

fn rerun_cmd(args: &[&std::ffi::OsStr]) -> (bool, String) {
    let out = Command::new(rerun())
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run the rerun CLI ({}): {e}. Run scripts/setup.sh, or set AGV_RERUN",
                rerun().display()
            )
        });
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

/// `rerun rrd print FILE`: the recording's chunks as rerun lists them (entity paths included).
pub fn rerun_print(p: &Path) -> String {
    let (ok, text) = rerun_cmd(&["rrd".as_ref(), "print".as_ref(), p.as_os_str()]);
    assert!(ok, "rerun rrd print {}: {text}", p.display());
    text
}

/// `rerun rrd verify FILE` must succeed and say it verified exactly one file.
pub fn verify_recording(p: &Path) {
    let (ok, text) = rerun_cmd(&["rrd".as_ref(), "verify".as_ref(), p.as_os_str()]);
    assert!(
        ok && text.contains("1 file verified without error"),
        "rerun rrd verify {}: {text}",
        p.display()
    );
}

/// `rerun rrd compare --unordered A B`: true if the recordings hold the same data.
pub fn recordings_equal(a: &Path, b: &Path) -> (bool, String) {
    rerun_cmd(&[
        "rrd".as_ref(),
        "compare".as_ref(),
        "--unordered".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
    ])
}

/// A fresh scratch folder under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    let base = std::env::var_os("CARGO_TARGET_TMPDIR")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    let d = base.join(format!("agv-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}
