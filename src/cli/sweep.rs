//! `agv sweep SPEC.toml --out DIR`: every run of a spec (worlds, seeds, a grid of overrides),
//! this process's shard of them, `--jobs` at a time; and `agv sweep-report DIR`, which merges
//! the shards' results.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use agv::robot::Robot;
use agv::sweep::{Keep, Shard, SweepOptions, SweepSpec, closed_loop, execute, plan, report};

/// The arguments of `agv sweep`.
#[derive(clap::Args)]
pub struct SweepArgs {
    /// The sweep spec: `worlds`, `seeds` and a `[grid]` of overrides by dotted key.
    spec: PathBuf,
    /// The folder of results (`results-I.jsonl`), the plan and the kept recordings; a sweep
    /// started again into the same folder skips the runs it finished.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Runs at a time (default: the machine's cores).
    #[arg(long, value_name = "J")]
    jobs: Option<usize>,
    /// Take shard I of N: the runs whose id hashes to I.
    #[arg(long, value_name = "I/N", value_parser = Shard::parse, conflicts_with = "shards")]
    shard: Option<Shard>,
    /// N shards, this one's index from the engine that started it: JOB_COMPLETION_INDEX
    /// (Kubernetes Indexed Jobs) or SLURM_ARRAY_TASK_ID (Slurm arrays; with no N given, N is
    /// SLURM_ARRAY_TASK_COUNT).
    #[arg(long, value_name = "N", num_args = 0..=1, default_missing_value = "0")]
    shards: Option<u64>,
    /// Keep the recordings of failed runs (run again with a recording), of all runs (recorded
    /// as they run), or none.
    #[arg(long, value_name = "WHICH", default_value = "failed", value_parser = str::parse::<Keep>)]
    record: Keep,
}

impl SweepArgs {
    /// Run this shard: 0 when every run of it passed, 1 when one failed, 130 when interrupted,
    /// 2 on a bad spec.
    pub fn run(self, robot: Option<&Path>) -> Result<ExitCode, String> {
        let spec = SweepSpec::load(&self.spec).map_err(|e| e.to_string())?;
        let robot = match (&spec.robot, robot) {
            (Some(s), Some(r)) if s != r => {
                return Err(format!(
                    "{}: names the robot file {}, and --robot says {}: say it once",
                    self.spec.display(),
                    s.display(),
                    r.display()
                ));
            }
            (Some(s), _) => s.clone(),
            (None, Some(r)) => r.to_path_buf(),
            (None, None) => Robot::default_path(),
        };
        let shard = match (self.shard, self.shards) {
            (Some(s), _) => s,
            (None, Some(n)) => Shard::from_env((n > 0).then_some(n), &|k| std::env::var(k).ok())?,
            (None, None) => Shard::ALL,
        };
        let jobs = self.jobs.unwrap_or_else(|| {
            std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
        });
        if jobs == 0 {
            return Err("--jobs must be at least 1".into());
        }
        let plan = plan(spec, robot).map_err(|e| e.to_string())?;
        let interrupt = Arc::new(AtomicBool::new(false));
        let flag = interrupt.clone();
        let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
        let opts = SweepOptions {
            out: self.out.clone(),
            jobs,
            shard,
            keep: self.record,
            interrupt: Some(interrupt.clone()),
        };
        println!(
            "sweep      {} runs in the plan ({} world(s) x {} combination(s) x {} seed(s)); shard {}/{} takes those whose id hashes to it; {jobs} at a time",
            plan.runs.len(),
            plan.spec.worlds.len(),
            plan.spec.combinations().len(),
            plan.spec.seeds.len(),
            shard.index,
            shard.count
        );
        let runner = closed_loop(&plan, Some(interrupt));
        let s = execute(&plan, &opts, &runner, &|l| println!("{l}"))?;
        println!(
            "shard      {} of its {} runs were done before; now {} passed, {} failed{}; results in {}",
            s.skipped,
            s.in_shard,
            s.passed,
            s.failed,
            if s.interrupted {
                " (interrupted: start it again to finish)"
            } else {
                ""
            },
            s.results.display()
        );
        if !s.not_repeatable.is_empty() {
            eprintln!(
                "error: {} failed run(s) did not repeat when run again with a recording: {}",
                s.not_repeatable.len(),
                s.not_repeatable.join(", ")
            );
            return Ok(ExitCode::from(2));
        }
        Ok(if s.interrupted {
            ExitCode::from(130)
        } else if s.failed > 0 {
            ExitCode::from(1)
        } else {
            ExitCode::SUCCESS
        })
    }
}

/// The arguments of `agv sweep-report`.
#[derive(clap::Args)]
pub struct SweepReportArgs {
    /// The sweep's folder (the --out of `agv sweep`); every results-*.jsonl in it is merged.
    dir: PathBuf,
    /// Write the report as JSON: runs, passed, failed, the groups, percentiles, the failing
    /// runs with their commands, and every merged result.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the report as one HTML page with every plot in it.
    #[arg(long, value_name = "FILE")]
    html: Option<PathBuf>,
    /// Write each plot as an SVG file into this folder (default: DIR/plots).
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    /// Also report every other swept key against this one, one line per value of it, on the
    /// runs that vary that key alone (a study run one factor at a time): plots of the success
    /// rate and the placement error (into the plot folder) and tables.
    #[arg(long, value_name = "KEY")]
    series: Option<String>,
    /// With --series: every table and plot once per value of this too (another swept key, or
    /// `world`); runs that vary it count as varying nothing else.
    #[arg(long, value_name = "KEY", requires = "series")]
    split: Option<String>,
    /// Write the --series tables here as Markdown (default: print them).
    #[arg(long, value_name = "FILE", requires = "series")]
    markdown: Option<PathBuf>,
}

impl SweepReportArgs {
    /// Print the report and write what was asked: 0 when every run passed, 1 when some failed
    /// or some planned runs have no result yet.
    pub fn run(self) -> Result<ExitCode, String> {
        let merged = report::merge(&self.dir)?;
        let doc = report::summary(&merged);
        // Into a pipe that closes early (`| head`), the rest is dropped, not a panic.
        say(report::render_text(&doc).trim_end());
        let mut plots = report::plots(&merged)?;
        if let Some(key) = &self.series {
            let s = agv::sweep::series::series(&merged, key, self.split.as_deref())?;
            plots.extend(s.plots);
            match &self.markdown {
                Some(p) => {
                    std::fs::write(p, &s.markdown)
                        .map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
                    say(&format!("markdown   {}", p.display()));
                }
                None => say(&format!("\n{}", s.markdown.trim_end())),
            }
        }
        let plot_dir = self.plots.clone().unwrap_or_else(|| self.dir.join("plots"));
        if !plots.is_empty() {
            std::fs::create_dir_all(&plot_dir)
                .map_err(|e| format!("{}: cannot make the folder: {e}", plot_dir.display()))?;
            for (stem, _, svg) in &plots {
                let p = plot_dir.join(format!("{stem}.svg"));
                std::fs::write(&p, svg)
                    .map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
            }
            say(&format!(
                "\nplots      {} SVG file(s) in {}",
                plots.len(),
                plot_dir.display()
            ));
        }
        if let Some(p) = &self.json {
            let text = serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())? + "\n";
            std::fs::write(p, text).map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
            say(&format!("json       {}", p.display()));
        }
        if let Some(p) = &self.html {
            let title = format!("agv sweep: {}", self.dir.display());
            std::fs::write(p, report::render_html(&doc, &plots, &title))
                .map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
            say(&format!("html       {}", p.display()));
        }
        let complete = merged.missing.is_empty();
        Ok(if doc["failed"].as_u64() == Some(0) && complete {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        })
    }
}

/// A line on stdout; into a pipe that closed early (`| head`), dropped rather than a panic.
fn say(text: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stdout().lock(), "{text}");
}
