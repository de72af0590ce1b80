//! Every world on many seeds: the regression suite as a table of truth-judged verdicts.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::{RunOptions, run};
use crate::robot::Robot;
use crate::world::World;

/// An inclusive range of seeds, written `A..B` (or one seed, `N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeedRange {
    /// The first seed.
    pub first: u64,
    /// The last seed, included (not below `first`).
    pub last: u64,
}

impl SeedRange {
    /// Every seed of the range, in order.
    pub fn seeds(self) -> impl Iterator<Item = u64> {
        self.first..=self.last
    }

    /// Seeds in the range (at least 1).
    pub fn len(self) -> u64 {
        self.last - self.first + 1
    }

    /// Always false: a range holds at least one seed.
    pub fn is_empty(self) -> bool {
        false
    }
}

impl FromStr for SeedRange {
    type Err = String;

    fn from_str(s: &str) -> Result<SeedRange, String> {
        let bad = || format!("`{s}` is not a seed range: write A..B (inclusive, A <= B) or N");
        let num = |t: &str| t.trim().parse::<u64>().map_err(|_| bad());
        let (first, last) = match s.split_once("..") {
            Some((a, b)) => (num(a)?, num(b.strip_prefix('=').unwrap_or(b))?),
            None => {
                let n = num(s)?;
                (n, n)
            }
        };
        if first > last {
            return Err(bad());
        }
        if last - first >= 100_000 {
            return Err(format!("`{s}`: at most 100000 seeds at once"));
        }
        Ok(SeedRange { first, last })
    }
}

/// One world on one seed.
#[derive(Debug, Clone)]
pub struct ScenarioResult {
    /// The world's name (or, if it did not load, its file name).
    pub world: String,
    /// The seed of the run.
    pub seed: u64,
    /// Did the run pass the world's expectations?
    pub pass: bool,
    /// A line: the outcome and figures on a pass, the verdict's reasons on a failure.
    pub detail: String,
    /// The collision monitor scored on truth, for a run that ran.
    pub monitor: Option<super::safety::MonitorScore>,
    /// The moving objects perception found, scored on the movers' truth, for a run that ran.
    pub detection: Option<super::movers::DetectionScore>,
    /// When the goal was truly reached (sim seconds), on a run that reached it.
    pub reached_at: Option<f64>,
}

/// Every world on every seed.
#[derive(Debug, Clone)]
pub struct ScenarioTable {
    /// The seeds every world ran on.
    pub seeds: SeedRange,
    /// World names in file order.
    pub worlds: Vec<String>,
    /// Sorted by world (in file order), then seed.
    pub results: Vec<ScenarioResult>,
}

impl ScenarioTable {
    /// How many runs failed.
    pub fn failed(&self) -> usize {
        self.results.iter().filter(|r| !r.pass).count()
    }

    /// World by seed, PASS or FAIL in each cell, a total per world and in all, then every
    /// failure with its reasons.
    pub fn render(&self) -> String {
        let mut out = String::new();
        let width = self
            .worlds
            .iter()
            .map(String::len)
            .max()
            .unwrap_or(5)
            .max(5);
        let _ = write!(out, "{:<width$}", "world");
        for s in self.seeds.seeds() {
            let _ = write!(out, " {:>5}", format!("s{s}"));
        }
        let _ = writeln!(out, "  passed");
        for w in &self.worlds {
            let _ = write!(out, "{w:<width$}");
            let mine: Vec<&ScenarioResult> =
                self.results.iter().filter(|r| &r.world == w).collect();
            for s in self.seeds.seeds() {
                let cell = mine
                    .iter()
                    .find(|r| r.seed == s)
                    .map_or("-", |r| if r.pass { "PASS" } else { "FAIL" });
                let _ = write!(out, " {cell:>5}");
            }
            let passed = mine.iter().filter(|r| r.pass).count();
            let _ = writeln!(out, "  {passed}/{}", mine.len());
        }
        let failed = self.failed();
        let _ = writeln!(
            out,
            "{} passed, {} failed",
            self.results.len() - failed,
            failed
        );
        for r in self.results.iter().filter(|r| !r.pass) {
            let _ = writeln!(out, "FAIL {} seed {}: {}", r.world, r.seed, r.detail);
        }
        out
    }
}

/// Run every world file on every seed, `jobs` runs at a time; `progress` gets one line per
/// run as it finishes. Each run depends on its world and seed only, so the order they run in
/// changes nothing.
pub fn scenarios(
    files: &[PathBuf],
    robot: &Robot,
    seeds: SeedRange,
    jobs: usize,
    progress: &(dyn Fn(&str) + Sync),
) -> ScenarioTable {
    let loaded: Vec<Result<World, String>> = files
        .iter()
        .map(|f| World::load(f).map_err(|e| e.to_string()))
        .collect();
    let names: Vec<String> = loaded
        .iter()
        .zip(files)
        .map(|(w, f)| match w {
            Ok(w) => w.name.clone(),
            Err(_) => f
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default(),
        })
        .collect();
    let work: Vec<(usize, u64)> = (0..files.len())
        .flat_map(|i| seeds.seeds().map(move |s| (i, s)))
        .collect();
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, work.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&(i, seed)) = work.get(k) else {
                        break;
                    };
                    let r = one(&loaded[i], &names[i], robot, seed);
                    progress(&format!(
                        "{} {} seed {}: {}",
                        if r.pass { "PASS" } else { "FAIL" },
                        r.world,
                        r.seed,
                        r.detail
                    ));
                    if let Ok(mut v) = results.lock() {
                        v.push((i, r));
                    }
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_default();
    results.sort_by_key(|(i, r)| (*i, r.seed));
    ScenarioTable {
        seeds,
        worlds: names,
        results: results.into_iter().map(|(_, r)| r).collect(),
    }
}

fn one(world: &Result<World, String>, name: &str, robot: &Robot, seed: u64) -> ScenarioResult {
    let fail = |detail: String| ScenarioResult {
        world: name.to_string(),
        seed,
        pass: false,
        detail,
        monitor: None,
        detection: None,
        reached_at: None,
    };
    let world = match world {
        Ok(w) => w,
        Err(e) => return fail(e.clone()),
    };
    let opts = RunOptions {
        seed,
        ..RunOptions::default()
    };
    match run(world, robot, &opts) {
        Ok(r) if r.verdict.pass => {
            let m = &r.metrics;
            ScenarioResult {
                world: name.to_string(),
                seed,
                pass: true,
                monitor: Some(r.monitor.clone()),
                detection: Some(r.detection.clone()),
                reached_at: match m.outcome {
                    super::Outcome::Reached { at } => Some(at),
                    _ => None,
                },
                detail: format!(
                    "{}, clearance {:.2} m, position max {:.1} mm, heading max {:.2} deg{}",
                    m.outcome,
                    m.min_clearance,
                    m.position_max * 1e3,
                    m.heading_max.to_degrees(),
                    m.path_efficiency()
                        .map_or(String::new(), |e| format!(", path efficiency {e:.2}"))
                ),
            }
        }
        Ok(r) => ScenarioResult {
            monitor: Some(r.monitor.clone()),
            detection: Some(r.detection.clone()),
            ..fail(r.verdict.failures.join("; "))
        },
        Err(e) => fail(e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_parse_inclusive_and_refuse_nonsense() {
        assert_eq!(
            "0..4".parse::<SeedRange>(),
            Ok(SeedRange { first: 0, last: 4 })
        );
        assert_eq!("0..4".parse::<SeedRange>().map(SeedRange::len), Ok(5));
        assert_eq!(
            "7".parse::<SeedRange>(),
            Ok(SeedRange { first: 7, last: 7 })
        );
        assert_eq!(
            "2..=3".parse::<SeedRange>(),
            Ok(SeedRange { first: 2, last: 3 })
        );
        for bad in ["4..0", "a..b", "", "1..", "-1..2", "0..1000000"] {
            assert!(bad.parse::<SeedRange>().is_err(), "{bad}");
        }
    }
}
