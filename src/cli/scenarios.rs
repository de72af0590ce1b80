//! `agv scenarios [DIR]`: every world of a folder run on every seed asked for, a table of
//! verdicts printed.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::{default_worlds_dir, load_robot, world_files};

/// The arguments of `agv scenarios`.
#[derive(clap::Args)]
pub struct ScenariosArgs {
    /// Folder of world files (default: worlds/).
    dir: Option<PathBuf>,
    /// The seeds to run every world on: an inclusive range `A..B`, or one seed.
    #[arg(long, default_value = "0..0", value_name = "A..B")]
    seeds: agv::run::SeedRange,
    /// Runs at a time (default: the machine's cores).
    #[arg(long, value_name = "J")]
    jobs: Option<usize>,
}

impl ScenariosArgs {
    /// Run them all with the robot of `--robot` (or the default robot): 0 if every run passes,
    /// 1 if any fails.
    pub fn run(self, robot: Option<&Path>) -> Result<ExitCode, String> {
        let ScenariosArgs { dir, seeds, jobs } = self;
        let robot = load_robot(robot)?;
        let dir = dir.unwrap_or_else(default_worlds_dir);
        let files = world_files(&dir)?;
        let jobs = jobs.unwrap_or_else(|| {
            std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
        });
        if jobs == 0 {
            return Err("--jobs must be at least 1".into());
        }
        let table = agv::run::scenarios(&files, &robot, seeds, jobs, &|line| println!("{line}"));
        println!();
        print!("{}", table.render());
        let failed = table.failed();
        Ok(if failed == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        })
    }
}
