//! The `agv` command line: run a world in closed loop, check world files, run every scenario.
//! Each subcommand lives in its own file under `src/cli/`; this file parses and dispatches.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

#[derive(Parser)]
#[command(
    name = "agv",
    version,
    about = "A navigation stack for a simulated AGV"
)]
struct Cli {
    /// The robot's TOML side file (its URDF is named inside it).
    #[arg(long, global = true, value_name = "FILE")]
    robot: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one world in closed loop and print a summary.
    Run(cli::run::RunArgs),
    /// Drive the default route with the cameras on and write every stereo frame with its truth.
    Render(cli::render::RenderArgs),
    /// Detect corners in a gray (or colour, converted) image file.
    Corners(cli::corners::CornersArgs),
    /// Match corners between a rectified stereo pair (seed §4: NCC mutual best, then the
    /// disparity-gradient limit).
    Stereo(cli::stereo::StereoArgs),
    /// Optic flow between two frames the seed's way (§6): Canny contours of FRAME0, the full
    /// flow at corners on them (pyramidal Lucas–Kanade), the normal flow along them, and the
    /// corners' flow propagated along each contour.
    Flow(cli::flow::FlowArgs),
    /// Time to contact (seed §7) from the optic flow of two frames of a camera approaching a
    /// surface: divergence, curl and deformation of the dominant surface, of coplanar groups of
    /// corners and of closed contours; τ = 2 / divergence for a frontal approach.
    Ttc(cli::ttc::TtcArgs),
    /// DROID (seed §4) on a folder written by `agv render`: every frame's left image with the
    /// camera pose the robot estimated (`world_from_left_estimated` in frames.json), corners
    /// tracked by a Kalman filter per point; prints the points at the end and, where the folder
    /// holds the render's depth and true poses, their 3-D error.
    Droid(cli::droid::DroidArgs),
    /// Obstacles from observables (seed §7) on a folder written by `agv render`: the floor in
    /// disparity space, what stands above it, distances by τ · v from the disparity's rate of
    /// change; scored against the render's ids and depth where the folder has them.
    Observables(cli::observables::ObservablesArgs),
    /// Track points from one frame into the next by pyramidal Lucas–Kanade (the corner step of
    /// `agv flow`, alone): for comparing with other trackers on the same points.
    Track(cli::track::TrackArgs),
    /// Validate world files; print one line per file.
    Check(cli::check::CheckArgs),
    /// Run every world in a folder and print a table of verdicts; fails if any fails.
    Scenarios(cli::scenarios::ScenariosArgs),
    /// Run a sweep spec (worlds x seeds x a grid of overrides), or one shard of it, and write
    /// one JSON line per run; started again, it skips the runs it finished.
    Sweep(cli::sweep::SweepArgs),
    /// Merge a sweep's shards and report: success rate with its interval, failures by reason,
    /// figures per world and per override value, plots, and the command that repeats each
    /// failing run.
    SweepReport(cli::sweep::SweepReportArgs),
    /// Watch a run live in a window: a 3-D view, the map with the costmap and the plan, the
    /// cameras with each stage's marks, plots; play, pause, step, change the speed, restart
    /// with another seed, world, detector or sources, drop a box or set a goal with a click.
    View(cli::view::ViewArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match real_main(cli) {
        Ok(code) => code,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}

fn real_main(cli: Cli) -> Result<ExitCode, String> {
    let robot = cli.robot.as_deref();
    match cli.command {
        Command::Run(args) => args.run(robot),
        Command::Render(args) => args.run(robot),
        Command::Corners(args) => args.run(),
        Command::Stereo(args) => args.run(),
        Command::Flow(args) => args.run(),
        Command::Ttc(args) => args.run(),
        Command::Droid(args) => args.run(),
        Command::Observables(args) => args.run(),
        Command::Track(args) => args.run(),
        Command::Check(args) => args.run(),
        Command::Scenarios(args) => args.run(robot),
        Command::Sweep(args) => args.run(robot),
        Command::SweepReport(args) => args.run(),
        Command::View(args) => args.run(robot),
    }
}
