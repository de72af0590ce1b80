//! `agv view`: the live view of a run (an egui window; see `agv::viewer`).

use std::path::PathBuf;
use std::process::ExitCode;

use agv::robot::Robot;

use super::{SeedArg, default_worlds_dir};

/// `agv view [WORLD] [--seed N] [--robot FILE]`.
#[derive(clap::Args)]
pub struct ViewArgs {
    /// The world file (default: worlds/aisle_loop.toml).
    world: Option<PathBuf>,
    #[command(flatten)]
    seed: SeedArg,
    /// The folder the window's world picker lists (default: worlds/).
    #[arg(long, value_name = "DIR")]
    worlds: Option<PathBuf>,
    /// Start playing at once (the window otherwise opens paused at the start).
    #[arg(long)]
    play: bool,
    /// Sim seconds per wall second to start with (0 or less: as fast as it goes).
    #[arg(long, value_name = "X", default_value_t = 1.0)]
    speed: f64,
    /// Start with the 3-D view off (on a machine without a GPU it is a render a frame).
    #[arg(long)]
    no_3d: bool,
    /// Close the window after this many wall seconds (unattended runs, scripts) and print the
    /// window's frame rate.
    #[arg(long, value_name = "S")]
    quit_after: Option<f64>,
    /// With --quit-after: write the window's pixels to this PNG just before closing.
    #[arg(long, value_name = "FILE.png", requires = "quit_after")]
    screenshot: Option<PathBuf>,
}

/// Is there a display a window can open on? (X11 only: the window is built without Wayland;
/// XWayland sets `DISPLAY` too.)
pub fn display() -> Option<String> {
    std::env::var("DISPLAY").ok().filter(|d| !d.is_empty())
}

impl ViewArgs {
    /// Open the window; exit 2 without a display, or when the world or the robot does not load.
    pub fn run(self, robot: Option<&std::path::Path>) -> Result<ExitCode, String> {
        let worlds = self.worlds.unwrap_or_else(default_worlds_dir);
        let world = self
            .world
            .unwrap_or_else(|| default_worlds_dir().join("aisle_loop.toml"));
        let robot_path = robot.map_or_else(Robot::default_path, |p| p.to_path_buf());
        if !self.speed.is_finite() {
            return Err(format!("--speed must be a number, got {}", self.speed));
        }
        if let Some(q) = self.quit_after
            && !(q.is_finite() && q > 0.0)
        {
            return Err(format!(
                "--quit-after must be a positive number of seconds, got {q}"
            ));
        }
        // Load both before anything opens: a bad file is an error on the terminal.
        agv::world::World::load(&world).map_err(|e| e.to_string())?;
        Robot::load(&robot_path).map_err(|e| e.to_string())?;
        if display().is_none() {
            eprintln!(
                "agv view: no display (DISPLAY is not set); record the run instead with `agv run {} --seed {} --record run.rrd` and open it in rerun",
                world.display(),
                self.seed.seed
            );
            return Ok(ExitCode::from(2));
        }
        let (seed, play, speed, no_3d) = (self.seed.seed, self.play, self.speed, self.no_3d);
        let script = self
            .quit_after
            .map(|q| agv::viewer::Script::new(q, self.screenshot.clone()));
        let outcome: std::rc::Rc<std::cell::RefCell<Left>> = Default::default();
        let keep = outcome.clone();
        let options = eframe::NativeOptions {
            viewport: eframe::egui::ViewportBuilder::default()
                .with_title(format!("agv view: {}", world.display()))
                .with_inner_size([1500.0, 950.0]),
            renderer: eframe::Renderer::Wgpu,
            // On lavapipe every fragment's dithering noise is paid for on the CPU.
            dithering: false,
            ..Default::default()
        };
        let mut setup_error = None;
        let result = eframe::run_native(
            "agv view",
            options,
            Box::new(|cc| {
                match agv::viewer::Viewer::new(&cc.egui_ctx, &world, &robot_path, seed, &worlds) {
                    Ok(mut v) => {
                        v.flat_out = speed <= 0.0;
                        v.speed = if speed > 0.0 {
                            speed.clamp(0.25, 16.0)
                        } else {
                            1.0
                        };
                        if play {
                            v.play();
                        }
                        v.script = script;
                        v.show_scene = !no_3d;
                        Ok(Box::new(Watched(v, keep)))
                    }
                    Err(e) => {
                        setup_error = Some(e.clone());
                        Err(e.into())
                    }
                }
            }),
        );
        let left = outcome.borrow_mut().take();
        if let Some((rate, shot, done)) = left {
            if let Some(f) = rate {
                println!(
                    "viewer: {} frames in {:.1} s ({:.1} frames/s) while the loop ran {} ticks to {:.1} s of sim time",
                    f.frames,
                    f.seconds,
                    f.frames as f64 / f.seconds.max(1e-9),
                    f.ticks,
                    f.sim_s
                );
            }
            match (shot, done) {
                (Some(p), None) => {
                    return Err(format!(
                        "{}: the window closed before its screenshot was taken",
                        p.display()
                    ));
                }
                (_, Some(Err(e))) => return Err(e),
                (Some(p), Some(Ok(()))) => {
                    println!("viewer: screenshot written to {}", p.display())
                }
                (None, _) => {}
            }
        }
        match (result, setup_error) {
            (_, Some(e)) => Err(e),
            (Ok(()), None) => Ok(ExitCode::SUCCESS),
            (Err(e), None) => Err(format!(
                "agv view: the window could not run ({e}); without a working display use `agv run --record run.rrd`"
            )),
        }
    }
}

/// What the window leaves behind when it closes: its frame rate, the screenshot asked for and
/// what became of it.
type Left = Option<(
    Option<agv::viewer::FrameRate>,
    Option<PathBuf>,
    Option<Result<(), String>>,
)>;

/// The viewer, reporting to the command when the window closes.
struct Watched(agv::viewer::Viewer, std::rc::Rc<std::cell::RefCell<Left>>);

impl Watched {
    fn leave(&mut self) {
        let script = self.0.script.as_ref();
        *self.1.borrow_mut() = Some((
            self.0.frame_rate(),
            script.and_then(|s| s.screenshot.clone()),
            script.and_then(|s| s.outcome()),
        ));
    }
}

impl eframe::App for Watched {
    fn ui(&mut self, ui: &mut eframe::egui::Ui, frame: &mut eframe::Frame) {
        self.0.ui(ui, frame);
    }
    fn on_exit(&mut self) {
        self.leave();
    }
}
