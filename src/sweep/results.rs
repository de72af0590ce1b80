//! One JSON line per run (`results-I.jsonl`): what a sweep writes, resumes from and reports on.
//!
//! Everything but `timing` depends on the run's world, seed and overrides only: the same on
//! every shard layout, every engine and every rerun of the same build. `timing` is wall-clock.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::spec::RunSpec;
use crate::run::{Outcome, RunReport};

/// The result of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The run's stable id.
    pub id: String,
    /// The world's name.
    pub world: String,
    /// The world file, as the spec resolved it.
    pub world_file: String,
    /// The seed.
    pub seed: u64,
    /// The overrides by key (values as JSON).
    pub overrides: BTreeMap<String, serde_json::Value>,
    /// `"PASS"` or `"FAIL"`, judged on truth against the world's `[expect]`.
    pub verdict: String,
    /// What truly happened: `reached`, `at rest`, `unsettled`, or `error` when the run could
    /// not be done.
    pub outcome: String,
    /// The outcome in words, with its time and distance.
    pub outcome_detail: String,
    /// Why it failed: one sentence per unmet expectation, or the error.
    pub reasons: Vec<String>,
    /// The run's figures (None when it could not be done).
    pub figures: Option<Figures>,
    /// Wall-clock figures: not the same from one machine or one load to the next.
    pub timing: Timing,
    /// The recording, relative to the sweep's folder, when one was kept.
    pub recording: Option<String>,
}

/// The truth-measured figures of a run (None where a figure does not exist).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    /// Sim seconds the run lasted.
    pub sim_time_s: f64,
    /// When the robot truly reached the goal, sim seconds.
    pub reached_at_s: Option<f64>,
    /// When the stack first declared a final status (reached, or the goal unreachable), sim
    /// seconds: its word, timed.
    #[serde(default)]
    pub declared_at_s: Option<f64>,
    /// Distance truly travelled, metres.
    pub path_m: f64,
    /// The shortest collision-free path through the mission on the true map, metres.
    pub shortest_path_m: Option<f64>,
    /// Travelled over shortest, on a run that reached the goal.
    pub path_efficiency: Option<f64>,
    /// Least chassis clearance, metres.
    pub min_clearance_m: Option<f64>,
    /// Contacts of the chassis with the world.
    pub collisions: usize,
    /// RMS and largest localisation errors after the world's `localise_within_s`.
    pub position_rms_m: Option<f64>,
    /// Largest position error, metres.
    pub position_max_m: Option<f64>,
    /// RMS heading error, degrees.
    pub heading_rms_deg: Option<f64>,
    /// Largest heading error, degrees.
    pub heading_max_deg: Option<f64>,
    /// Distance from the goal at the end, metres.
    pub final_goal_distance_m: f64,
    /// Plans the planner made.
    pub plans: u32,
    /// Recovery rounds the navigator started.
    pub recovery_rounds: u32,
    /// Times the localiser re-localised.
    pub relocalisations: u32,
    /// Seconds the collision monitor's stop zone acted.
    pub monitor_stop_s: f64,
    /// Share of the localised time with the monitor stopping for nothing truly there.
    pub monitor_false_stop_share: f64,
    /// Longest time to stop once something truly entered the stop zone (None: one never came).
    pub monitor_worst_time_to_stop_s: Option<f64>,
    /// Times the time-to-contact reflex fired.
    pub reflex_fired: u32,
    /// Seconds the robot yielded to moving objects (None in results written before it was
    /// recorded, 2026-12-23).
    #[serde(default)]
    pub yielded_s: Option<f64>,
    /// Times the robot pulled aside for something coming head-on (None in results written
    /// before it was recorded, 2026-12-24).
    #[serde(default)]
    pub pull_asides: Option<u32>,
    /// Points perception sent to the obstacle layer as obstacles (scored for placement).
    #[serde(default)]
    pub placed_points: u64,
    /// Median distance of those points to the nearest true surface, metres.
    #[serde(default)]
    pub placement_p50_m: Option<f64>,
    /// 90th percentile of it, metres.
    #[serde(default)]
    pub placement_p90_m: Option<f64>,
    /// Share of them farther than 0.3 m from any true surface.
    #[serde(default)]
    pub placement_far_share: Option<f64>,
    /// The rectification's self-calibration 20 s into the run (at its end if shorter): the
    /// largest of its roll, pitch and yaw errors against the true rig, degrees (None: off).
    #[serde(default)]
    pub selfcal_residual_deg: Option<f64>,
    /// Its yaw error alone then (estimate minus truth), degrees: the angle that moves every
    /// disparity.
    #[serde(default)]
    pub selfcal_yaw_residual_deg: Option<f64>,
}

/// Wall-clock figures of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall seconds of the run.
    pub wall_s: f64,
    /// Sim seconds per wall second.
    pub real_time_factor: f64,
    /// Mean wall milliseconds a frame of the stereo, flow, DROID and time-to-contact stages.
    pub stereo_ms: f64,
    /// Flow, ms a frame.
    pub flow_ms: f64,
    /// DROID, ms a frame.
    pub droid_ms: f64,
    /// Time to contact, ms a frame.
    pub ttc_ms: f64,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl RunResult {
    /// Did the run pass?
    pub fn passed(&self) -> bool {
        self.verdict == "PASS"
    }

    fn base(run: &RunSpec) -> RunResult {
        RunResult {
            id: run.id.clone(),
            world: run.world.clone(),
            world_file: run.world_file.display().to_string(),
            seed: run.seed,
            overrides: super::overrides::to_json(&run.overrides),
            verdict: "FAIL".into(),
            outcome: "error".into(),
            outcome_detail: String::new(),
            reasons: Vec::new(),
            figures: None,
            timing: Timing::default(),
            recording: None,
        }
    }

    /// A run that could not be done (its files did not load, it panicked, ...).
    pub fn error(run: &RunSpec, why: String, wall_s: f64) -> RunResult {
        let mut r = RunResult::base(run);
        r.outcome_detail = why.clone();
        r.reasons = vec![why];
        r.timing.wall_s = wall_s;
        r
    }

    /// The result of a finished run.
    pub fn from_report(run: &RunSpec, rep: &RunReport) -> RunResult {
        let m = &rep.metrics;
        let mut r = RunResult::base(run);
        let mut reasons = rep.verdict.failures.clone();
        if let Some(f) = &rep.failure {
            reasons.push(format!("the run stopped on an error: {f}"));
        }
        r.verdict = if rep.verdict.pass && rep.failure.is_none() {
            "PASS".into()
        } else {
            "FAIL".into()
        };
        r.outcome = m.outcome.name().to_string();
        r.outcome_detail = m.outcome.to_string();
        r.reasons = reasons;
        let hz = rep.vision.control_hz.max(1.0);
        r.figures = Some(Figures {
            sim_time_s: m.sim_time,
            reached_at_s: match m.outcome {
                Outcome::Reached { at } => Some(at),
                _ => None,
            },
            declared_at_s: m.declared_at,
            path_m: m.path_length,
            shortest_path_m: m.shortest_path,
            path_efficiency: m.path_efficiency(),
            min_clearance_m: finite(m.min_clearance),
            collisions: m.collisions.len(),
            position_rms_m: finite(m.position_rms),
            position_max_m: finite(m.position_max),
            heading_rms_deg: finite(m.heading_rms.to_degrees()),
            heading_max_deg: finite(m.heading_max.to_degrees()),
            final_goal_distance_m: m.final_goal_distance,
            plans: m.plans,
            recovery_rounds: rep.nav.recovery_rounds,
            relocalisations: rep.nav.relocalisations,
            monitor_stop_s: rep.monitor.stop_ticks as f64 / hz,
            monitor_false_stop_share: rep.monitor.false_stop_share(),
            monitor_worst_time_to_stop_s: rep.monitor.worst_time_to_stop(),
            reflex_fired: rep.vision.reflex_fired,
            yielded_s: Some(rep.nav.yield_ticks as f64 / hz),
            pull_asides: Some(rep.nav.pull_asides),
            placed_points: rep.placement.points,
            placement_p50_m: rep.placement.p50,
            placement_p90_m: rep.placement.p90,
            placement_far_share: rep.placement.far_share,
            selfcal_residual_deg: rep.calibration.scored_residual_deg(),
            selfcal_yaw_residual_deg: rep
                .calibration
                .scored()
                .map(|e| rep.calibration.residual_deg(e)[2]),
        });
        r.timing = Timing {
            wall_s: m.wall_time,
            real_time_factor: m.real_time_factor,
            stereo_ms: rep.vision.stereo_ms.mean,
            flow_ms: rep.vision.flow_ms.mean,
            droid_ms: rep.vision.droid_ms.mean,
            ttc_ms: rep.vision.ttc_ms.mean,
        };
        r
    }

    /// The result without what the wall clock and the sweep's folder decide: two runs of the
    /// same world, seed and overrides on the same build give equal ones, whatever the shards.
    pub fn deterministic(&self) -> RunResult {
        RunResult {
            timing: Timing::default(),
            recording: None,
            ..self.clone()
        }
    }

    /// One line: verdict, id, and the outcome or the reasons.
    pub fn line(&self) -> String {
        let what = if self.passed() {
            let f = self.figures.as_ref();
            format!(
                "{}, clearance {}",
                self.outcome_detail,
                f.and_then(|f| f.min_clearance_m)
                    .map_or("-".into(), |c| format!("{c:.2} m"))
            )
        } else {
            self.reasons.join("; ")
        };
        format!("{} {}: {what}", self.verdict, self.id)
    }
}

/// The results file of shard `index` in `dir`.
pub fn results_file(dir: &Path, index: u64) -> PathBuf {
    dir.join(format!("results-{index}.jsonl"))
}

/// Read a results file: every complete line. A last line cut short (a sweep killed while it
/// wrote) is left out, and its byte offset returned so that a resume can cut it off; a broken
/// line before the last is an error that names the file and the line.
pub fn read_results(path: &Path) -> Result<(Vec<RunResult>, u64), String> {
    let text = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), 0)),
        Err(e) => return Err(format!("{}: cannot read: {e}", path.display())),
    };
    let mut out = Vec::new();
    let mut good = 0u64;
    let mut offset = 0usize;
    let lines: Vec<&[u8]> = text.split_inclusive(|b| *b == b'\n').collect();
    for (n, line) in lines.iter().enumerate() {
        let last = n + 1 == lines.len();
        offset += line.len();
        let complete = line.ends_with(b"\n");
        let body = line.strip_suffix(b"\n").unwrap_or(line);
        if body.iter().all(u8::is_ascii_whitespace) {
            if complete {
                good = offset as u64;
            }
            continue;
        }
        match (serde_json::from_slice::<RunResult>(body), complete) {
            (Ok(r), true) => {
                out.push(r);
                good = offset as u64;
            }
            (Err(e), true) if !last => {
                return Err(format!(
                    "{}:{}: not a run result: {e} (the file is damaged; remove that line and the sweep reruns the run)",
                    path.display(),
                    n + 1
                ));
            }
            // The last line, cut short or broken: left out, and cut off on resume.
            _ => break,
        }
    }
    Ok((out, good))
}

/// Appends results to a shard's file, one flushed line each, holding the file locked so that
/// two processes cannot write one shard.
pub struct ResultsWriter {
    file: std::fs::File,
    path: PathBuf,
}

impl ResultsWriter {
    /// Open (creating) the shard's file for appending, cut to `keep` bytes (the complete lines
    /// [`read_results`] found), locked against other writers.
    pub fn open(path: &Path, keep: u64) -> Result<ResultsWriter, String> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(path)
            .map_err(|e| format!("{}: cannot open for writing: {e}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(format!(
                    "{}: another sweep is writing this shard now (each shard needs its own index)",
                    path.display()
                ));
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(format!("{}: cannot lock: {e}", path.display()));
            }
        }
        file.set_len(keep)
            .map_err(|e| format!("{}: cannot cut off a partial line: {e}", path.display()))?;
        Ok(ResultsWriter {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Append one result as a line, flushed to the file before it returns.
    pub fn write(&mut self, r: &RunResult) -> Result<(), String> {
        let mut line = serde_json::to_string(r)
            .map_err(|e| format!("{}: cannot write a result: {e}", self.path.display()))?;
        line.push('\n');
        use std::io::Seek as _;
        self.file
            .seek(std::io::SeekFrom::End(0))
            .and_then(|_| self.file.write_all(line.as_bytes()))
            .and_then(|()| self.file.flush())
            .map_err(|e| format!("{}: cannot write a result: {e}", self.path.display()))
    }
}
