//! `agv check WORLD...`: world files validated, one line per file.

use std::path::PathBuf;
use std::process::ExitCode;

use agv::world::World;

/// The arguments of `agv check`.
#[derive(clap::Args)]
pub struct CheckArgs {
    #[arg(required = true)]
    worlds: Vec<PathBuf>,
}

impl CheckArgs {
    /// Load every world file and print what it holds: 0 if all load, 2 if any does not.
    pub fn run(&self) -> Result<ExitCode, String> {
        let mut bad = 0;
        for p in &self.worlds {
            match World::load(p) {
                Ok(w) => println!(
                    "ok    {}: {} ({} factory solids, {} targets, {} unexpected, {} movers)",
                    p.display(),
                    w.name,
                    w.factory.solids.len(),
                    w.factory.targets.len(),
                    w.unexpected.len(),
                    w.movers.len()
                ),
                Err(e) => {
                    bad += 1;
                    eprintln!("error {e}");
                }
            }
        }
        Ok(if bad == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(2)
        })
    }
}
