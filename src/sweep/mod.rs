//! Sweeps: many closed-loop runs over worlds, seeds and a grid of overrides, on the cores of
//! one machine or sharded over a cluster's engine (`agv sweep`), and the report that merges
//! their results (`agv sweep-report`).
//!
//! A run's result depends on its world, seed and overrides only (the closed loop is
//! deterministic), so runs shard perfectly: each process takes the runs whose id hashes to its
//! shard, appends one JSON line per finished run to its own `results-I.jsonl`, and skips what
//! is already there when it starts again. No scheduler lives here: the engine (Kubernetes
//! Indexed Jobs, Slurm arrays, Ray) starts the shards, and the report merges their files.

pub mod overrides;
pub mod plot;
pub mod report;
pub mod results;
pub mod series;
pub mod spec;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

pub use overrides::Override;
pub use results::{RunResult, read_results, results_file};
pub use spec::{Plan, RunSpec, Shard, SweepSpec, plan};

use crate::run::{RunOptions, run};

/// Which runs keep their recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// Failed runs only (the default): a failed run is run again with a recording, and the
    /// second run must give the same result as the first.
    Failed,
    /// Every run records as it runs.
    All,
    /// None.
    None,
}

impl FromStr for Keep {
    type Err = String;

    fn from_str(s: &str) -> Result<Keep, String> {
        match s {
            "failed" => Ok(Keep::Failed),
            "all" => Ok(Keep::All),
            "none" => Ok(Keep::None),
            _ => Err(format!("`{s}`: keep the recordings of failed, all or none")),
        }
    }
}

/// How a sweep runs.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The folder of results, recordings and the plan.
    pub out: PathBuf,
    /// Runs at a time.
    pub jobs: usize,
    /// The runs this process takes.
    pub shard: Shard,
    /// Which recordings to keep.
    pub keep: Keep,
    /// Set from outside (Ctrl-C): no new runs start, and the runs under way end without a
    /// result (the next start runs them again).
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// What one process of a sweep did.
#[derive(Debug, Clone, Default)]
pub struct SweepSummary {
    /// Runs of the plan in this shard.
    pub in_shard: usize,
    /// ... already in the results file when it started.
    pub skipped: usize,
    /// ... run now, passed.
    pub passed: usize,
    /// ... run now, failed.
    pub failed: usize,
    /// The sweep was interrupted before it ran every run.
    pub interrupted: bool,
    /// The results file it wrote.
    pub results: PathBuf,
    /// Failed runs whose second run (the one recorded) did not give the first's result: the
    /// closed loop was not deterministic there, which is a bug.
    pub not_repeatable: Vec<String>,
}

/// Runs one run, with a recording to the path when given: the result, or None when it was
/// interrupted (it has no result then).
pub type Runner<'a> = dyn Fn(&RunSpec, Option<&Path>) -> Option<RunResult> + Sync + 'a;

/// The closed loop of `agv run` as a sweep's runner, for runs of `plan`.
pub fn closed_loop(
    plan: &Plan,
    interrupt: Option<Arc<AtomicBool>>,
) -> impl Fn(&RunSpec, Option<&Path>) -> Option<RunResult> + Sync + '_ {
    move |r: &RunSpec, record: Option<&Path>| {
        let start = std::time::Instant::now();
        let wall = || start.elapsed().as_secs_f64();
        // The spec's `[set]`, then the run's own overrides.
        let all: Vec<_> = plan.spec.set.iter().chain(&r.overrides).cloned().collect();
        let world = match overrides::load_world(&r.world_file, &all) {
            Ok(w) => w,
            Err(e) => return Some(RunResult::error(r, e.to_string(), wall())),
        };
        let robot = match overrides::load_robot(&plan.robot, &all) {
            Ok(w) => w,
            Err(e) => return Some(RunResult::error(r, e.to_string(), wall())),
        };
        let opts = RunOptions {
            seed: r.seed,
            record: record.map(Path::to_path_buf),
            interrupt: interrupt.clone(),
            ..RunOptions::default()
        };
        let out =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(&world, &robot, &opts)));
        match out {
            Ok(Ok(rep)) if rep.interrupted => None,
            Ok(Ok(rep)) => Some(RunResult::from_report(r, &rep)),
            Ok(Err(e)) => Some(RunResult::error(r, e.to_string(), wall())),
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                Some(RunResult::error(
                    r,
                    format!(
                        "the run panicked (a bug; please report it with this run's command): {msg}"
                    ),
                    wall(),
                ))
            }
        }
    }
}

/// The plan as `sweep.json` in the sweep's folder: what the report counts the results against
/// and takes the robot file from. Written whole to a temporary file and renamed, so shards that
/// start together never leave a torn one.
fn write_plan(plan: &Plan, out: &Path, shard: Shard) -> Result<(), String> {
    let runs: Vec<serde_json::Value> = plan
        .runs
        .iter()
        .map(|r| {
            serde_json::json!({
                "id": r.id,
                "world": r.world,
                "world_file": r.world_file.display().to_string(),
                "seed": r.seed,
                "varied": r.varied,
                "overrides": overrides::to_json(&r.overrides),
            })
        })
        .collect();
    let grid: serde_json::Map<String, serde_json::Value> = plan
        .spec
        .grid
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                serde_json::to_value(v).unwrap_or(serde_json::Value::Null),
            )
        })
        .collect();
    let doc = serde_json::json!({
        "spec": plan.spec.file.display().to_string(),
        "robot": plan.robot.display().to_string(),
        "worlds": plan.spec.worlds.iter().map(|w| w.display().to_string()).collect::<Vec<_>>(),
        "seeds": format!("{}..{}", plan.spec.seeds.first, plan.spec.seeds.last),
        "set": overrides::to_json(&plan.spec.set),
        "grid": grid,
        "runs": runs,
    });
    let text = serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())? + "\n";
    let path = out.join("sweep.json");
    let tmp = out.join(format!(
        ".sweep.json.{}-{}-{}",
        shard.index,
        shard.count,
        std::process::id()
    ));
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, &path))
        .map_err(|e| format!("{}: cannot write the plan: {e}", path.display()))
}

/// Run this shard's runs of `plan` that its results file does not hold yet, `opts.jobs` at a
/// time, with `runner`; `progress` gets a line per finished run.
pub fn execute(
    plan: &Plan,
    opts: &SweepOptions,
    runner: &Runner,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<SweepSummary, String> {
    let out = &opts.out;
    std::fs::create_dir_all(out)
        .map_err(|e| format!("{}: cannot make the sweep's folder: {e}", out.display()))?;
    write_plan(plan, out, opts.shard)?;
    let path = results_file(out, opts.shard.index);
    let (done, keep_bytes) = read_results(&path)?;
    let writer = Mutex::new(results::ResultsWriter::open(&path, keep_bytes)?);
    let done: BTreeSet<String> = done.into_iter().map(|r| r.id).collect();
    let mine: Vec<&RunSpec> = plan
        .runs
        .iter()
        .filter(|r| opts.shard.owns(&r.id))
        .collect();
    let todo: Vec<&RunSpec> = mine
        .iter()
        .copied()
        .filter(|r| !done.contains(&r.id))
        .collect();
    let recordings = out.join("recordings");
    if opts.keep != Keep::None && !todo.is_empty() {
        std::fs::create_dir_all(&recordings)
            .map_err(|e| format!("{}: cannot make the folder: {e}", recordings.display()))?;
    }
    let summary = Mutex::new(SweepSummary {
        in_shard: mine.len(),
        skipped: mine.len() - todo.len(),
        results: path.clone(),
        ..SweepSummary::default()
    });
    let error: Mutex<Option<String>> = Mutex::new(None);
    let stop = || {
        opts.interrupt
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst))
            || error.lock().map_or(true, |e| e.is_some())
    };
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.clamp(1, todo.len().max(1)) {
            scope.spawn(|| {
                while !stop() {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(run) = todo.get(k) else { break };
                    let rel = format!("recordings/{}.rrd", run.id);
                    let rec = out.join(&rel);
                    let first = runner(run, (opts.keep == Keep::All).then_some(rec.as_path()));
                    let Some(mut r) = first else {
                        let _ = std::fs::remove_file(&rec);
                        continue;
                    };
                    if opts.keep == Keep::All {
                        r.recording = Some(rel.clone());
                    }
                    if !r.passed() && opts.keep == Keep::Failed {
                        let Some(again) = runner(run, Some(&rec)) else {
                            let _ = std::fs::remove_file(&rec);
                            continue;
                        };
                        if again.deterministic() != r.deterministic() {
                            progress(&format!(
                                "warning: {} gave another result when run again with a recording (the closed loop should repeat bit for bit; this is a bug): first {}, then {}",
                                run.id,
                                r.line(),
                                again.line()
                            ));
                            if let Ok(mut s) = summary.lock() {
                                s.not_repeatable.push(run.id.clone());
                            }
                        }
                        r.recording = Some(rel);
                    }
                    let written = writer.lock().map_err(|e| e.to_string()).and_then(|mut w| w.write(&r));
                    if let Err(e) = written {
                        if let Ok(mut slot) = error.lock() {
                            slot.get_or_insert(e);
                        }
                        break;
                    }
                    if let Ok(mut s) = summary.lock() {
                        if r.passed() {
                            s.passed += 1;
                        } else {
                            s.failed += 1;
                        }
                    }
                    let n = finished.fetch_add(1, Ordering::SeqCst) + 1;
                    progress(&format!("[{n}/{}] {}", todo.len(), r.line()));
                }
            });
        }
    });
    if let Some(e) = error.into_inner().ok().flatten() {
        return Err(e);
    }
    let mut s = summary.into_inner().map_err(|e| e.to_string())?;
    s.interrupted = s.skipped + s.passed + s.failed < s.in_shard;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    fn small_plan() -> Plan {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let spec = SweepSpec::from_str(
            "worlds = [\"worlds/open_hall.toml\", \"worlds/pallet_in_aisle.toml\"]\nseeds = \"0..4\"\n[grid]\n\"expect.min_clearance\" = [0.1, 0.2]\n",
            &root.join("s.toml"),
        )
        .unwrap();
        plan(spec, crate::robot::Robot::default_path()).unwrap()
    }

    /// A stand-in for the closed loop: fails every third seed, counts its calls.
    fn fake(
        calls: &AtomicU64,
    ) -> impl Fn(&RunSpec, Option<&Path>) -> Option<RunResult> + Sync + '_ {
        move |r: &RunSpec, rec: Option<&Path>| {
            calls.fetch_add(1, Ordering::SeqCst);
            if let Some(p) = rec {
                std::fs::write(p, b"rrd").ok()?;
            }
            let mut res = RunResult::error(r, "stand-in".into(), 0.0);
            if !r.seed.is_multiple_of(3) {
                res.verdict = "PASS".into();
                res.reasons.clear();
            }
            Some(res)
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("agv-sweep-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_killed_sweep_resumes_and_shards_merge_to_the_whole() {
        let p = small_plan();
        assert_eq!(p.runs.len(), 20);
        let dir = tmp("resume");
        let calls = AtomicU64::new(0);
        let opts = SweepOptions {
            out: dir.clone(),
            jobs: 2,
            shard: Shard::ALL,
            keep: Keep::Failed,
            interrupt: None,
        };
        let s = execute(&p, &opts, &fake(&calls), &|_| {}).unwrap();
        assert_eq!((s.in_shard, s.passed, s.failed, s.skipped), (20, 12, 8, 0));
        // Failed runs are run again with a recording, which is kept.
        assert_eq!(calls.load(Ordering::SeqCst), 28);
        let (all, _) = read_results(&results_file(&dir, 0)).unwrap();
        for r in &all {
            assert_eq!(r.recording.is_some(), !r.passed(), "{}", r.id);
            if let Some(rec) = &r.recording {
                assert!(dir.join(rec).is_file());
            }
        }
        // Killed while it wrote: three whole lines and half a fourth are left.
        let text = std::fs::read_to_string(results_file(&dir, 0)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let cut = format!(
            "{}\n{}\n{}\n{}",
            lines[0],
            lines[1],
            lines[2],
            &lines[3][..20]
        );
        std::fs::write(results_file(&dir, 0), cut).unwrap();
        calls.store(0, Ordering::SeqCst);
        let opts = SweepOptions {
            keep: Keep::None,
            ..opts
        };
        let s = execute(&p, &opts, &fake(&calls), &|_| {}).unwrap();
        assert_eq!(s.skipped, 3);
        assert_eq!(
            calls.load(Ordering::SeqCst),
            17,
            "only the runs not finished run"
        );
        let (again, _) = read_results(&results_file(&dir, 0)).unwrap();
        assert_eq!(again.len(), 20);
        let ids = |v: &[RunResult]| v.iter().map(|r| r.id.clone()).collect::<BTreeSet<_>>();
        assert_eq!(ids(&again), ids(&all));
        // A third start has nothing left to do.
        calls.store(0, Ordering::SeqCst);
        let s = execute(&p, &opts, &fake(&calls), &|_| {}).unwrap();
        assert_eq!((s.skipped, calls.load(Ordering::SeqCst)), (20, 0));

        // Four shards in one folder: disjoint files whose union is the whole.
        let dir4 = tmp("shards");
        let mut union = Vec::new();
        for i in 0..4 {
            let o = SweepOptions {
                out: dir4.clone(),
                shard: Shard::new(i, 4).unwrap(),
                ..opts.clone()
            };
            execute(&p, &o, &fake(&calls), &|_| {}).unwrap();
            union.extend(read_results(&results_file(&dir4, i)).unwrap().0);
        }
        assert_eq!(union.len(), 20);
        assert_eq!(ids(&union), ids(&all));
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(&dir4);
    }

    #[test]
    fn a_broken_line_inside_the_results_is_an_error_that_names_it() {
        let dir = tmp("broken");
        std::fs::create_dir_all(&dir).unwrap();
        let f = results_file(&dir, 0);
        std::fs::write(&f, "{\"id\": 1}\n").unwrap();
        assert_eq!(
            read_results(&f).unwrap().0.len(),
            0,
            "a broken last line is left out"
        );
        std::fs::write(&f, "{\"id\": 1}\n{}\n").unwrap();
        let e = read_results(&f).unwrap_err();
        assert!(e.contains(":1:") && e.contains("damaged"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
