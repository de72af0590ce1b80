//! `agv sweep` and `agv sweep-report` end to end, with the real closed loop: one spec run
//! unsharded, and again in 4 shards as tasks of a real local Ray cluster (deploy/ray_sweep.py),
//! merge to the same results; a killed shard resumes; a failing run's reproduce command repeats
//! it alone; a bad spec is refused before anything runs.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn agv() -> Command {
    Command::new(env!("CARGO_BIN_EXE_agv"))
}

fn python() -> PathBuf {
    PathBuf::from(std::env::var_os("AGV_VENV").unwrap_or_else(|| "/var/tmp/agv-venv".into()))
        .join("bin/python")
}

fn run(cmd: &mut Command) -> (i32, String) {
    let out = cmd.output().expect("the command starts");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

fn report(dir: &Path) -> Value {
    let json = dir.join("report.json");
    let (rc, text) = run(agv()
        .arg("sweep-report")
        .arg(dir)
        .arg("--json")
        .arg(&json)
        .arg("--html")
        .arg(dir.join("report.html")));
    assert!(rc == 0 || rc == 1, "sweep-report {}: {text}", dir.display());
    serde_json::from_str(&std::fs::read_to_string(&json).expect("report.json")).expect("JSON")
}

/// The merged results without what the wall clock and the folder decide.
fn deterministic(doc: &Value) -> Vec<Value> {
    doc["results"]
        .as_array()
        .expect("results")
        .iter()
        .map(|r| {
            let mut r = r.clone();
            r["timing"] = Value::Null;
            r["recording"] = Value::Null;
            r
        })
        .collect()
}

#[test]
fn a_sweep_through_ray_in_four_shards_merges_to_the_unsharded_results() {
    let dir = common::scratch("sweep");
    let world = common::root().join("worlds/pallet_in_aisle.toml");
    let spec = dir.join("spec.toml");
    // The deadline of 10 s fails (the goal is reached after about 15 s), 60 s passes.
    std::fs::write(
        &spec,
        format!(
            "worlds = [\"{}\"]\nseeds = \"0..1\"\n[grid]\n\"expect.within_s\" = [10.0, 60.0]\n",
            world.display()
        ),
    )
    .unwrap();

    let one = dir.join("unsharded");
    let (rc, text) = run(agv()
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(&one)
        .args(["--jobs", "2"]));
    assert_eq!(rc, 1, "two runs fail their deadline: {text}");
    let a = report(&one);
    assert_eq!(
        (
            a["runs"].as_u64(),
            a["passed"].as_u64(),
            a["failed"].as_u64()
        ),
        (Some(4), Some(2), Some(2)),
        "{a:#}"
    );
    assert_eq!(a["missing"].as_u64(), Some(0));
    // The failed runs were run again with a recording, which rerun reads.
    for f in a["failing"].as_array().unwrap() {
        let rec = one.join(
            f["recording"]
                .as_str()
                .expect("a failed run keeps its recording"),
        );
        common::verify_recording(&rec);
    }
    assert!(
        a["failures_by_reason"][0]["reason"]
            .as_str()
            .unwrap()
            .contains('#'),
        "{a:#}"
    );
    assert!(
        std::fs::read_to_string(one.join("report.html"))
            .unwrap()
            .contains("<svg")
    );

    let four = dir.join("ray");
    let (rc, text) = run(Command::new(python())
        .arg(common::root().join("deploy/ray_sweep.py"))
        .arg(&spec)
        .arg("--out")
        .arg(&four)
        .args([
            "--shards",
            "4",
            "--num-cpus",
            "2",
            "--agv",
            env!("CARGO_BIN_EXE_agv"),
            // The recordings of failed runs are tested above; here only the results count.
            "--record",
            "none",
        ]));
    assert_eq!(rc, 1, "every shard finished, some runs failed: {text}");
    let shards = text.lines().filter(|l| l.starts_with("shard ")).count();
    assert_eq!(shards, 4, "a line per shard: {text}");
    let b = report(&four);
    assert_eq!(
        deterministic(&a),
        deterministic(&b),
        "the merged results differ"
    );
    let files = std::fs::read_dir(&four)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.file_name().to_string_lossy().starts_with("results-"))
        })
        .count();
    assert_eq!(files, 4, "a results file per shard");

    // A shard killed while it wrote its last line: started again, it runs that run only, and
    // the run repeats exactly in a new process.
    let results = one.join("results-0.jsonl");
    let text = std::fs::read_to_string(&results).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let cut = format!("{}\n{}", lines[..3].join("\n"), &lines[3][..40]);
    std::fs::write(&results, cut).unwrap();
    let (rc, out) = run(agv()
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(&one)
        .args(["--jobs", "2", "--record", "none"]));
    assert!(rc == 0 || rc == 1, "{out}");
    assert!(out.contains("3 of its 4 runs were done before"), "{out}");
    assert_eq!(out.matches("[1/1]").count(), 1, "{out}");
    let again = report(&one);
    assert_eq!(deterministic(&again), deterministic(&a));

    // The command the report gives for a failing run repeats it alone, failing the same way.
    let f = &a["failing"][0];
    let cmd = f["command"].as_str().unwrap();
    assert!(cmd.contains("--set expect.within_s=10"), "{cmd}");
    let words: Vec<String> = cmd
        .split_whitespace()
        .skip(1)
        .map(|w| w.trim_matches('\'').to_string())
        .collect();
    let (rc, out) = run(agv().current_dir(&dir).args(&words));
    assert_eq!(rc, 1, "{cmd}: {out}");
    let id = f["id"].as_str().unwrap();
    let mine = a["results"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["id"] == id)
        .unwrap();
    let clearance = mine["figures"]["min_clearance_m"].as_f64().unwrap();
    assert!(
        out.contains(&format!("minimum clearance {clearance:.3} m")),
        "the repeated run gives the sweep's clearance {clearance:.3}: {out}"
    );
    common::verify_recording(&dir.join(format!("{id}.rrd")));
}

#[test]
fn a_bad_spec_is_refused_before_anything_runs() {
    let dir = common::scratch("sweep-bad");
    let spec = dir.join("spec.toml");
    let world = common::root().join("worlds/pallet_in_aisle.toml");
    std::fs::write(
        &spec,
        format!(
            "worlds = [\"{}\"]\nseeds = \"0..3\"\n[grid]\n\"camera_model.focal_error\" = [0.0, 0.5]\n",
            world.display()
        ),
    )
    .unwrap();
    let (rc, text) = run(agv()
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(dir.join("out")));
    assert_eq!(rc, 2, "{text}");
    assert!(
        text.contains("focal_error") && text.contains("0.5"),
        "{text}"
    );
    assert!(!dir.join("out").exists(), "nothing ran");
    let (rc, text) = run(agv()
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(dir.join("out"))
        .args(["--shard", "4/4"]));
    assert_eq!(rc, 2, "{text}");
    assert!(text.contains("I/N"), "{text}");
    let (rc, text) = run(agv()
        .env_remove("JOB_COMPLETION_INDEX")
        .env_remove("SLURM_ARRAY_TASK_ID")
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(dir.join("out"))
        .args(["--shards", "4"]));
    assert_eq!(rc, 2, "{text}");
    assert!(text.contains("JOB_COMPLETION_INDEX"), "{text}");
    let (rc, text) = run(agv().arg("sweep-report").arg(dir.join("nothing")));
    assert_eq!(rc, 2, "{text}");
}
