//! `agv render WORLD --out DIR`: the default route driven with the cameras on, every stereo
//! frame written with its truth (the folder `agv droid` reads), after timing the renderer.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use agv::robot::Robot;
use agv::run::RunOptions;
use agv::world::World;

use super::{SeedArg, load_robot, median};

/// The arguments of `agv render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    world: PathBuf,
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    #[arg(long, default_value_t = 20)]
    frames: usize,
    #[command(flatten)]
    seed: SeedArg,
    /// No camera noise, blur, vibration or calibration error.
    #[arg(long)]
    ideal: bool,
}

impl RenderArgs {
    /// Render the frames with the robot of `--robot` (or the default robot).
    pub fn run(&self, robot: Option<&Path>) -> Result<ExitCode, String> {
        let robot = load_robot(robot)?;
        let world = World::load(&self.world).map_err(|e| e.to_string())?;
        if self.frames == 0 {
            return Err("--frames must be at least 1".into());
        }
        render_frames(
            &world,
            &robot,
            &self.out,
            self.frames,
            self.seed.seed,
            self.ideal,
        )
    }
}

/// Time a stereo step of the renderer against a bare clear + readback, then run the world
/// with a frame writer: `frames` stereo frames with their truth written under `out`.
fn render_frames(
    world: &World,
    robot: &Robot,
    out: &Path,
    frames: usize,
    seed: u64,
    ideal: bool,
) -> Result<ExitCode, String> {
    use agv::render::Renderer;
    let model = if ideal {
        agv::sensors::camera::CameraModel::ideal()
    } else {
        robot.truth.camera_model.clone()
    };
    let (k, l, r) = model.true_rig(&robot.cameras);
    // Speed first, on a quiet machine state: a stereo step (two renders + readback) at the start
    // pose against a bare clear + readback of the same targets.
    let mut scene = Renderer::new(world, &k, 2).map_err(|e| e.to_string())?;
    let mut bare = Renderer::bare(&k, 2).map_err(|e| e.to_string())?;
    let robot_pose = world.start.to_isometry3(0.0);
    let cams = [(robot_pose * l).inverse(), (robot_pose * r).inverse()];
    let time = |rd: &mut Renderer| -> Result<f64, String> {
        let mut ms = Vec::new();
        for _ in 0..21 {
            let t = std::time::Instant::now();
            rd.render(&cams, &[]).map_err(|e| e.to_string())?;
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        Ok(median(ms))
    };
    let scene_ms = time(&mut scene)?;
    let bare_ms = time(&mut bare)?;
    let adapter = scene.adapter().to_string();
    drop(scene);
    drop(bare);

    let mut writer =
        agv::run::frames::FrameWriter::new(out, frames, world, robot, &k, seed, &adapter)
            .map_err(|e| e.to_string())?;
    let opts = RunOptions {
        seed,
        ideal_cameras: ideal,
        ..RunOptions::default()
    };
    let t = std::time::Instant::now();
    let report =
        agv::run::run_with(world, robot, &opts, Some(&mut writer)).map_err(|e| e.to_string())?;
    let wall = t.elapsed().as_secs_f64();
    println!("adapter    {adapter}");
    println!(
        "render     {scene_ms:.2} ms per stereo step ({} x {}, two renders + readback), bare clear + readback {bare_ms:.2} ms: ratio {:.2}",
        k.width,
        k.height,
        scene_ms / bare_ms
    );
    println!(
        "frames     {frames} written to {} in {wall:.2} s wall ({:.1} s simulated; file writing {:.0} ms)",
        out.display(),
        report.metrics.sim_time,
        writer.write_ms
    );
    Ok(ExitCode::SUCCESS)
}
