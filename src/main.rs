//! The `agv` command line: run a world in closed loop, check world files, run every scenario.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::{Parser, Subcommand};

use agv::robot::RobotModel;
use agv::run::{RunOptions, RunReport, run};
use agv::world::World;

mod droid_cmd;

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
    Run {
        /// The world file (default: worlds/aisle_loop.toml).
        world: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Write a rerun recording here.
        #[arg(long, value_name = "FILE.rrd")]
        record: Option<PathBuf>,
        /// Write one CSV row per control tick: t,x_true,y_true,yaw_true,x_est,y_est,yaw_est.
        #[arg(long, value_name = "FILE.csv")]
        trajectory: Option<PathBuf>,
        /// Write the obstacle layer at the end of the run: one `x,y` row (metres) per occupied
        /// cell, what the stack believed stood in its way.
        #[arg(long, value_name = "FILE.csv")]
        obstacles: Option<PathBuf>,
        /// Stop after this many sim seconds.
        #[arg(long, value_name = "S")]
        max_time: Option<f64>,
        /// No vision: the stack sees only the factory map and cannot detect unexpected obstacles
        /// (the cameras still render into a recording). Much faster.
        #[arg(long)]
        blind: bool,
        /// Cameras without noise, blur, vibration or calibration error.
        #[arg(long)]
        ideal_cameras: bool,
        /// The corner detector of the vision stack (harris, wang-brady, susan), over the
        /// world's `[perception] detector` and the robot file's.
        #[arg(long, value_name = "NAME")]
        detector: Option<String>,
        /// The optic flow of the left camera (wave, hildreth, gong-brady, or off), over the
        /// robot file's `[perception] flow`.
        #[arg(long, value_name = "METHOD")]
        flow: Option<String>,
        /// What feeds the obstacle layer: stereo, droid (DROID alone, stereo matching off) or
        /// both; over the world's and the robot file's `[perception] obstacle_sources`.
        #[arg(long, value_name = "SOURCES")]
        obstacle_sources: Option<String>,
    },
    /// Drive the default route with the cameras on and write every stereo frame with its truth.
    Render {
        world: PathBuf,
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        #[arg(long, default_value_t = 20)]
        frames: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// No camera noise, blur, vibration or calibration error.
        #[arg(long)]
        ideal: bool,
    },
    /// Detect corners in a gray (or colour, converted) image file.
    Corners {
        image: PathBuf,
        #[arg(long, default_value = "harris")]
        detector: String,
        #[arg(long, default_value_t = 500)]
        max: usize,
        /// Write {"corners": [[x, y, score], ...]} here (pixel centres at integers, best first).
        #[arg(long, value_name = "FILE.json")]
        json: Option<PathBuf>,
        /// Detect this many times and print the median milliseconds of detection alone.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// Write the image with the corners marked here (a red ring round each, its centre
        /// pixel yellow).
        #[arg(long, value_name = "FILE.png")]
        draw: Option<PathBuf>,
    },
    /// Match corners between a rectified stereo pair (seed §4: NCC mutual best, then the
    /// disparity-gradient limit).
    Stereo {
        left: PathBuf,
        right: PathBuf,
        /// Largest disparity searched, pixels.
        #[arg(long, default_value_t = 160.0)]
        max_disparity: f32,
        #[arg(long, default_value = "harris")]
        detector: String,
        /// Corners per image.
        #[arg(long, default_value_t = 500)]
        max: usize,
        /// Skip the disparity-gradient verification (mutual-best matching alone).
        #[arg(long)]
        no_verify: bool,
        /// Candidates per left corner: 1 is the seed's mutual best; more lets the neighbours'
        /// disparity-gradient support choose among them (PMF).
        #[arg(long, default_value_t = 1)]
        candidates: usize,
        /// Write {"matches": [[x, y, d], ...]} here: (x, y) in the left image, d = x_left - x_right.
        #[arg(long, value_name = "FILE.json")]
        json: Option<PathBuf>,
        /// Match this many times and print the median milliseconds of matching alone (corner
        /// detection and image loading excluded).
        #[arg(long, default_value_t = 1)]
        repeat: usize,
    },
    /// Optic flow between two frames the seed's way (§6): Canny contours of FRAME0, the full
    /// flow at corners on them (pyramidal Lucas–Kanade), the normal flow along them, and the
    /// corners' flow propagated along each contour.
    Flow {
        frame0: PathBuf,
        frame1: PathBuf,
        /// Propagation along the contours: wave (Gong–Brady–Wang wave–diffusion), hildreth, or
        /// gong-brady (Hildreth's with the second-order constraint).
        #[arg(long, default_value = "wave")]
        method: String,
        /// The corner detector (harris, wang-brady, susan).
        #[arg(long, default_value = "harris")]
        detector: String,
        /// Corners detected in FRAME0 (those on a contour are tracked).
        #[arg(long, default_value_t = 500)]
        max: usize,
        /// Write {"corners": [[x, y, u, v], ...], "edges": [[x, y, u, v, nx, ny, normal], ...]}
        /// here: (u, v) the displacement from FRAME0 to FRAME1, pixels; (nx, ny) the unit
        /// gradient; `normal` the measured normal component (null where too weak).
        #[arg(long, value_name = "FILE.json")]
        json: Option<PathBuf>,
        /// Compute this many times and print the median milliseconds of the flow computation
        /// alone, and of each stage.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// Write FRAME0 with the contours, the flow along them and at the corners drawn as
        /// arrows (scaled by --scale) here.
        #[arg(long, value_name = "FILE.png")]
        draw: Option<PathBuf>,
        /// Arrow length per pixel of flow, for --draw.
        #[arg(long, default_value_t = 8.0)]
        scale: f32,
    },
    /// DROID (seed §4) on a folder written by `agv render`: every frame's left image with the
    /// camera pose the robot estimated (`world_from_left_estimated` in frames.json), corners
    /// tracked by a Kalman filter per point; prints the points at the end and, where the folder
    /// holds the render's depth and true poses, their 3-D error.
    Droid {
        dir: PathBuf,
        /// Write the final points here: id, position, covariance, visibility, sightings.
        #[arg(long, value_name = "FILE.json")]
        json: Option<PathBuf>,
        /// The corner detector (harris, wang-brady, susan).
        #[arg(long, default_value = "harris")]
        detector: String,
        /// Corners detected a frame.
        #[arg(long, default_value_t = 500)]
        max: usize,
        /// Start new points from stereo matches with the right images where there is one
        /// (otherwise every point starts from its viewing ray).
        #[arg(long)]
        stereo: bool,
    },
    /// Track points from one frame into the next by pyramidal Lucas–Kanade (the corner step of
    /// `agv flow`, alone): for comparing with other trackers on the same points.
    Track {
        frame0: PathBuf,
        frame1: PathBuf,
        /// The points: {"points": [[x, y], ...]} (pixel centres at integers); a file of
        /// `agv corners --json` ({"corners": [[x, y, score], ...]}) also does.
        #[arg(long, value_name = "FILE.json")]
        points: PathBuf,
        /// Side of the square window, pixels (odd; 21 as OpenCV's default).
        #[arg(long, default_value_t = 21)]
        window: usize,
        /// Pyramid levels above the image (3 as OpenCV's maxLevel 3).
        #[arg(long, default_value_t = 3)]
        levels: usize,
        /// Write {"tracks": [[x, y, u, v] or null, ...]} here, one per point in order.
        #[arg(long, value_name = "FILE.json")]
        json: Option<PathBuf>,
        /// Track this many times and print the median milliseconds of the tracking alone (both
        /// pyramids included, image and point loading excluded).
        #[arg(long, default_value_t = 1)]
        repeat: usize,
    },
    /// Validate world files; print one line per file.
    Check {
        #[arg(required = true)]
        worlds: Vec<PathBuf>,
    },
    /// Run every world in a folder and print a table of verdicts; fails if any fails.
    Scenarios {
        /// Folder of world files (default: worlds/).
        dir: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

fn default_worlds_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("worlds")
}

fn load_robot(path: Option<&Path>) -> Result<RobotModel, String> {
    let p = path.map_or_else(RobotModel::default_path, Path::to_path_buf);
    RobotModel::load(&p).map_err(|e| e.to_string())
}

fn print_report(r: &RunReport) {
    let m = &r.metrics;
    println!("world      {} (seed {})", r.world, r.seed);
    println!(
        "outcome    {}{}",
        m.status.name(),
        match &m.status {
            agv::nav::NavStatus::Unreachable(why) => format!(" ({why})"),
            _ => m
                .end_time
                .map_or(String::new(), |t| format!(" at {t:.1} s")),
        }
    );
    println!(
        "path       {:.1} m travelled, {} plan(s)",
        m.path_length, m.plans
    );
    println!(
        "safety     {} collision(s), minimum clearance {:.3} m",
        m.collisions.len(),
        m.min_clearance
    );
    println!(
        "localiser  position RMS {:.1} mm (max {:.1} mm), heading RMS {:.3} deg (max {:.3} deg), {} bearings used, {} gated",
        m.position_rms * 1e3,
        m.position_max * 1e3,
        m.heading_rms.to_degrees(),
        m.heading_max.to_degrees(),
        m.bearings_accepted,
        m.bearings_rejected
    );
    let v = &r.vision;
    if v.frames > 0 {
        println!(
            "vision     {} stereo pairs, {:.0} {} corners and {:.0} verified matches a pair; obstacle cells {} at the end ({} at most)",
            v.frames,
            v.mean_corners,
            v.detector,
            v.mean_matches,
            v.obstacle_cells,
            v.max_obstacle_cells
        );
        if v.flow_frames > 0 {
            println!(
                "flow       {} on {} frames: {:.0} corners tracked and {:.0} edgels a frame, {:.0} % of them reached by a corner's flow",
                v.flow,
                v.flow_frames,
                v.mean_flow_corners,
                v.mean_flow_edgels,
                100.0 * v.flow_reached
            );
        }
        if v.droid_frames > 0 {
            println!(
                "droid      on {} frames: {:.0} points ({:.0} visible, {:.0} matched, {:.1} spawned a frame, innovation {:.2}); surface {:.0} facets, {:.0} drivable; {:.1} obstacle and {:.1} floor points a frame to the map",
                v.droid_frames,
                v.droid_points,
                v.droid_visible,
                v.droid_matched,
                v.droid_spawned,
                v.droid_innovation,
                v.droid_facets,
                v.droid_drivable,
                v.droid_obstacle_points,
                v.droid_floor_points
            );
        }
        println!("obstacles  from {}", v.sources);
        let budget = 1e3 / v.camera_hz / 3.0;
        let stereo = if v.sources == "droid" {
            "corners (stereo matching off)"
        } else {
            "stereo"
        };
        println!(
            "stages     {stereo} {:.1} ms a pair (at most {:.1}), flow {:.1} ms a frame (at most {:.1}), droid {:.1} (at most {:.1}): {:.0} %, {:.0} % and {:.0} % of the {:.1} ms a frame has at 3x real time",
            v.stereo_ms[0],
            v.stereo_ms[1],
            v.flow_ms[0],
            v.flow_ms[1],
            v.droid_ms[0],
            v.droid_ms[1],
            100.0 * v.stereo_ms[0] / budget,
            100.0 * v.flow_ms[0] / budget,
            100.0 * v.droid_ms[0] / budget,
            budget
        );
        if v.flow_frames > 0 {
            let s = v.flow_steps_ms;
            println!(
                "flow steps edges {:.1} ms, normal flow {:.1}, corners {:.1}, tracking {:.1}, propagation {:.1}",
                s[0], s[1], s[2], s[3], s[4]
            );
        }
    } else {
        println!("vision     off (--blind): the factory map only");
    }
    println!(
        "speed      {:.1} s simulated in {:.2} s wall: real-time factor {:.1}",
        m.sim_time, m.wall_time, m.real_time_factor
    );
    println!("verdict    {}", r.verdict);
    if let Some(e) = &r.recording_error {
        eprintln!("warning: {e}");
    }
}

fn world_files(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let rd = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: cannot list worlds: {e}", dir.display()))?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!(
            "{}: no .toml world files in this folder",
            dir.display()
        ));
    }
    Ok(files)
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
    match cli.command {
        Command::Run {
            world,
            seed,
            record,
            trajectory,
            obstacles,
            max_time,
            blind,
            ideal_cameras,
            detector,
            flow,
            obstacle_sources,
        } => {
            if let Some(f) = &flow
                && f != "off"
                && !agv::perception::flow::METHODS.contains(&f.as_str())
            {
                return Err(format!(
                    "--flow: unknown optic-flow method `{f}`; choose one of: {}, or off",
                    agv::perception::flow::METHODS.join(", ")
                ));
            }
            if let Some(d) = &detector
                && !agv::perception::corners::DETECTORS.contains(&d.as_str())
            {
                return Err(format!(
                    "--detector: unknown corner detector `{d}`; choose one of: {}",
                    agv::perception::corners::DETECTORS.join(", ")
                ));
            }
            if let Some(o) = &obstacle_sources
                && agv::perception::ObstacleSources::by_name(o).is_none()
            {
                return Err(format!(
                    "--obstacle-sources: {}",
                    agv::perception::ObstacleSources::unknown(o)
                ));
            }
            let robot = load_robot(cli.robot.as_deref())?;
            let path = world.unwrap_or_else(|| default_worlds_dir().join("aisle_loop.toml"));
            let world = World::load(&path).map_err(|e| e.to_string())?;
            let interrupt = Arc::new(AtomicBool::new(false));
            let flag = interrupt.clone();
            // A second Ctrl-C after the first is ignored here; the run ends at its next tick.
            let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
            let opts = RunOptions {
                seed,
                max_time,
                record: record.clone(),
                trajectory,
                progress: true,
                interrupt: Some(interrupt),
                blind,
                ideal_cameras,
                detector,
                flow,
                obstacle_sources,
            };
            let report = run(&world, &robot, &opts).map_err(|e| e.to_string())?;
            print_report(&report);
            if let Some(p) = &obstacles {
                let mut text = String::from("x,y\n");
                for c in &report.vision.final_cells {
                    text += &format!("{:.3},{:.3}\n", c[0], c[1]);
                }
                std::fs::write(p, text).map_err(|e| {
                    format!("{}: cannot write the obstacle cells: {e}", p.display())
                })?;
            }
            if let Some(r) = &record
                && report.recording_error.is_none()
            {
                println!(
                    "recording  {} (open with: rerun {})",
                    r.display(),
                    r.display()
                );
            }
            if let Some(f) = &report.failure {
                eprintln!("error: {f}");
                return Ok(ExitCode::from(2));
            }
            Ok(if report.interrupted {
                ExitCode::from(130)
            } else if report.verdict.pass {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        Command::Render {
            world,
            out,
            frames,
            seed,
            ideal,
        } => {
            let robot = load_robot(cli.robot.as_deref())?;
            let world = World::load(&world).map_err(|e| e.to_string())?;
            if frames == 0 {
                return Err("--frames must be at least 1".into());
            }
            render_frames(&world, &robot, &out, frames, seed, ideal)
        }
        Command::Corners {
            image,
            detector,
            max,
            json,
            repeat,
            draw,
        } => corners_cmd(
            &image,
            &detector,
            max,
            json.as_deref(),
            repeat,
            draw.as_deref(),
        ),
        Command::Stereo {
            left,
            right,
            max_disparity,
            detector,
            max,
            no_verify,
            candidates,
            json,
            repeat,
        } => stereo_cmd(
            [&left, &right],
            StereoChoice {
                max_disparity,
                verify: !no_verify,
                candidates,
            },
            &detector,
            max,
            json.as_deref(),
            repeat,
        ),
        Command::Flow {
            frame0,
            frame1,
            method,
            detector,
            max,
            json,
            repeat,
            draw,
            scale,
        } => flow_cmd(
            [&frame0, &frame1],
            &method,
            &detector,
            max,
            json.as_deref(),
            repeat,
            draw.as_deref().map(|p| (p, scale)),
        ),
        Command::Droid {
            dir,
            json,
            detector,
            max,
            stereo,
        } => droid_cmd::droid_cmd(&droid_cmd::DroidArgs {
            dir,
            json,
            detector,
            max,
            stereo,
        })
        .map(|()| ExitCode::SUCCESS),
        Command::Track {
            frame0,
            frame1,
            points,
            window,
            levels,
            json,
            repeat,
        } => track_cmd(
            [&frame0, &frame1],
            &points,
            (window, levels),
            json.as_deref(),
            repeat,
        ),
        Command::Check { worlds } => {
            let mut bad = 0;
            for p in &worlds {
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
        Command::Scenarios { dir, seed } => {
            let robot = load_robot(cli.robot.as_deref())?;
            let dir = dir.unwrap_or_else(default_worlds_dir);
            let files = world_files(&dir)?;
            println!(
                "{:<24} {:>12} {:>8} {:>6} {:>10} {:>9} {:>6}  verdict",
                "world", "outcome", "time s", "coll", "clear m", "pos mm", "RTF"
            );
            let mut failed = 0;
            for f in &files {
                let world = match World::load(f) {
                    Ok(w) => w,
                    Err(e) => {
                        failed += 1;
                        println!(
                            "{:<24} error: {e}",
                            f.file_stem()
                                .map(|s| s.to_string_lossy().to_string())
                                .unwrap_or_default()
                        );
                        continue;
                    }
                };
                let opts = RunOptions {
                    seed,
                    ..RunOptions::default()
                };
                match run(&world, &robot, &opts) {
                    Ok(r) => {
                        let m = &r.metrics;
                        if !r.verdict.pass {
                            failed += 1;
                        }
                        println!(
                            "{:<24} {:>12} {:>8.1} {:>6} {:>10.3} {:>9.1} {:>6.1}  {}",
                            world.name,
                            m.status.name(),
                            m.end_time.unwrap_or(m.sim_time),
                            m.collisions.len(),
                            m.min_clearance,
                            m.position_max * 1e3,
                            m.real_time_factor,
                            r.verdict
                        );
                    }
                    Err(e) => {
                        failed += 1;
                        println!("{:<24} error: {e}", world.name);
                    }
                }
            }
            println!("{} passed, {} failed", files.len() - failed, failed);
            Ok(if failed == 0 {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn render_frames(
    world: &World,
    robot: &RobotModel,
    out: &Path,
    frames: usize,
    seed: u64,
    ideal: bool,
) -> Result<ExitCode, String> {
    use agv::render::Renderer;
    let model = if ideal {
        agv::sensors::camera::CameraModel::ideal()
    } else {
        robot.camera_model.clone()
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

/// Load an image file as 8-bit gray, with an error that names the file.
fn load_gray(path: &Path) -> Result<agv::perception::image::ImageF32, String> {
    let img = image::open(path).map_err(|e| {
        format!(
            "{}: cannot read the image: {e} (PNG files are supported)",
            path.display()
        )
    })?;
    let g = img.to_luma8();
    agv::perception::image::ImageF32::from_u8(g.width() as usize, g.height() as usize, g.as_raw())
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// The gray image in colour with a red ring of radius 3 round each corner and its nearest pixel
/// yellow, written as PNG.
fn draw_corners(
    img: &agv::perception::image::ImageF32,
    corners: &[agv::perception::corners::Corner],
    path: &Path,
) -> Result<(), String> {
    let (w, h) = (img.width as u32, img.height as u32);
    let mut out = image::RgbImage::from_fn(w, h, |x, y| {
        let v = img.get(x as usize, y as usize).clamp(0.0, 255.0) as u8;
        image::Rgb([v, v, v])
    });
    let mut put = |x: f32, y: f32, c: [u8; 3]| {
        let (x, y) = (x.round(), y.round());
        if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
            out.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    };
    for c in corners {
        for k in 0..24 {
            let a = k as f32 * std::f32::consts::TAU / 24.0;
            put(c.x + 3.0 * a.cos(), c.y + 3.0 * a.sin(), [255, 40, 40]);
        }
        put(c.x, c.y, [255, 230, 0]);
    }
    out.save(path)
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

struct StereoChoice {
    max_disparity: f32,
    verify: bool,
    candidates: usize,
}

fn stereo_cmd(
    paths: [&Path; 2],
    choice: StereoChoice,
    detector: &str,
    max: usize,
    json: Option<&Path>,
    repeat: usize,
) -> Result<ExitCode, String> {
    use agv::perception::stereo::{StereoMatcher, StereoParams};
    if max == 0 || repeat == 0 || choice.candidates == 0 {
        return Err("--max, --repeat and --candidates must be at least 1".into());
    }
    let verify = choice.verify;
    let params_candidates = choice.candidates;
    let params = StereoParams {
        max_disparity: choice.max_disparity,
        verify,
        candidates: choice.candidates,
        ..Default::default()
    };
    params
        .validate()
        .map_err(|e| format!("--max-disparity: {e}"))?;
    let mut det = agv::perception::corners::by_name(detector, max).ok_or_else(|| {
        format!(
            "unknown detector `{detector}`; choose one of: {}",
            agv::perception::corners::DETECTORS.join(", ")
        )
    })?;
    let [l, r] = load_pair(paths, "a rectified pair has two images of one size")?;
    let (lc, rc) = (det.detect(&l), det.detect(&r));
    let mut matcher = StereoMatcher::new(params);
    let mut ms = Vec::with_capacity(repeat);
    let mut found = Vec::new();
    for _ in 0..repeat {
        let t = std::time::Instant::now();
        found = matcher.match_pair(&l, &r, &lc, &rc);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let doc = serde_json::json!({
        "matches": found.iter().map(|m| [m.left[0], m.left[1], m.disparity]).collect::<Vec<_>>()
    });
    match json {
        Some(p) => std::fs::write(p, doc.to_string())
            .map_err(|e| format!("{}: cannot write: {e}", p.display()))?,
        None => println!("{doc}"),
    }
    let st = matcher.stats;
    eprintln!(
        "{} + {} {} corners, {} candidate pairs, {} {}, {} accepted{}",
        st.left_corners,
        st.right_corners,
        det.name(),
        st.candidates,
        st.mutual,
        if params_candidates > 1 {
            "paired by support"
        } else {
            "mutual best"
        },
        st.accepted,
        if verify {
            " by the DGL"
        } else {
            " (no verification)"
        }
    );
    if repeat > 1 {
        println!(
            "median {:.3} ms over {repeat} runs (stereo matching)",
            median(ms)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Two images that must be of one size (`why` says so in the error).
fn load_pair(
    paths: [&Path; 2],
    why: &str,
) -> Result<[agv::perception::image::ImageF32; 2], String> {
    let a = load_gray(paths[0])?;
    let b = load_gray(paths[1])?;
    if (a.width, a.height) != (b.width, b.height) {
        return Err(format!(
            "{} is {}x{} but {} is {}x{}: {why}",
            paths[0].display(),
            a.width,
            a.height,
            paths[1].display(),
            b.width,
            b.height
        ));
    }
    Ok([a, b])
}

/// The points of a JSON file: {"points": [[x, y], ...]} or {"corners": [[x, y, ...], ...]}.
fn load_points(path: &Path) -> Result<Vec<(f32, f32)>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read the points: {e}", path.display()))?;
    let doc: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        format!(
            "{}:{}:{}: not JSON: {e}",
            path.display(),
            e.line(),
            e.column()
        )
    })?;
    let list = doc
        .get("points")
        .or_else(|| doc.get("corners"))
        .and_then(|v| v.as_array())
        .ok_or_else(|| {
            format!(
                "{}: expected {{\"points\": [[x, y], ...]}} (or agv corners' {{\"corners\": ...}})",
                path.display()
            )
        })?;
    list.iter()
        .enumerate()
        .map(|(i, p)| {
            let xy = p.as_array().filter(|a| a.len() >= 2).and_then(|a| {
                let (x, y) = (a[0].as_f64()?, a[1].as_f64()?);
                (x.is_finite() && y.is_finite()).then_some((x as f32, y as f32))
            });
            xy.ok_or_else(|| {
                format!(
                    "{}: point {i} is not [x, y] with two finite numbers: {p}",
                    path.display()
                )
            })
        })
        .collect()
}

fn track_cmd(
    paths: [&Path; 2],
    points: &Path,
    (window, levels): (usize, usize),
    json: Option<&Path>,
    repeat: usize,
) -> Result<ExitCode, String> {
    use agv::perception::flow::{LkParams, PyramidLk};
    if repeat == 0 {
        return Err("--repeat must be at least 1".into());
    }
    if window < 3 || window % 2 == 0 || window > 101 {
        return Err(format!(
            "--window {window}: must be odd, from 3 to 101 pixels"
        ));
    }
    if levels > 8 {
        return Err(format!("--levels {levels}: at most 8"));
    }
    let [f0, f1] = load_pair(paths, "the two frames must be of one size")?;
    let pts = load_points(points)?;
    let mut lk = PyramidLk::new(LkParams {
        half_window: window / 2,
        levels,
        ..LkParams::default()
    });
    let mut ms = Vec::with_capacity(repeat);
    let mut out = Vec::new();
    for _ in 0..repeat {
        let t = std::time::Instant::now();
        out = lk.track(&f0, &f1, &pts)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let tracks: Vec<serde_json::Value> = pts
        .iter()
        .zip(&out)
        .map(|(p, q)| match q {
            Some(q) => serde_json::json!([p.0, p.1, q.0 - p.0, q.1 - p.1]),
            None => serde_json::Value::Null,
        })
        .collect();
    let doc = serde_json::json!({ "tracks": tracks });
    match json {
        Some(p) => std::fs::write(p, doc.to_string())
            .map_err(|e| format!("{}: cannot write: {e}", p.display()))?,
        None => println!("{doc}"),
    }
    eprintln!(
        "{} of {} points tracked ({window} x {window} window, {levels} levels)",
        out.iter().filter(|q| q.is_some()).count(),
        pts.len()
    );
    if repeat > 1 {
        let fastest = ms.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "median {:.3} ms over {repeat} runs, fastest {fastest:.3} ms (tracking {} points)",
            median(ms),
            pts.len()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn flow_cmd(
    paths: [&Path; 2],
    method: &str,
    detector: &str,
    max: usize,
    json: Option<&Path>,
    repeat: usize,
    draw: Option<(&Path, f32)>,
) -> Result<ExitCode, String> {
    use agv::perception::flow::{self, EdgeFlow, FlowParams};
    if max == 0 || repeat == 0 {
        return Err("--max and --repeat must be at least 1".into());
    }
    if let Some((_, scale)) = draw
        && !(scale.is_finite() && scale > 0.0)
    {
        return Err(format!("--scale {scale}: must be a positive number"));
    }
    let propagation = flow::method_by_name(method).ok_or_else(|| {
        format!(
            "--method: unknown method `{method}`; choose one of: {}",
            flow::METHODS.join(", ")
        )
    })?;
    let det = agv::perception::corners::by_name(detector, max).ok_or_else(|| {
        format!(
            "--detector: unknown detector `{detector}`; choose one of: {}",
            agv::perception::corners::DETECTORS.join(", ")
        )
    })?;
    let [f0, f1] = load_pair(paths, "the two frames must be of one size")?;
    let mut ef = EdgeFlow::new(FlowParams::default(), det, propagation);
    let mut ms = Vec::with_capacity(repeat);
    let mut stages: Vec<[f64; 5]> = Vec::with_capacity(repeat);
    let mut field = Default::default();
    for _ in 0..repeat {
        let t = std::time::Instant::now();
        field = ef.compute(&f0, &f1)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        stages.push(ef.stage_ms);
    }
    let field: flow::FlowField = field;
    let edges: Vec<_> = field
        .contours
        .iter()
        .zip(&field.edgels)
        .flat_map(|(c, fl)| {
            c.edgels.iter().zip(fl).map(|(e, f)| {
                let normal = f.normal.is_finite().then_some(f.normal);
                serde_json::json!([e.x, e.y, f.u, f.v, e.nx, e.ny, normal])
            })
        })
        .collect();
    let doc = serde_json::json!({
        "corners": field.corners.iter().map(|c| [c.x, c.y, c.u, c.v]).collect::<Vec<_>>(),
        "edges": edges,
    });
    match json {
        Some(p) => std::fs::write(p, doc.to_string())
            .map_err(|e| format!("{}: cannot write: {e}", p.display()))?,
        None => println!("{doc}"),
    }
    if let Some((p, scale)) = draw {
        draw_flow(&f0, &field, scale, p)?;
    }
    eprintln!(
        "{} contours, {} edgels; {} {} corners, {} on contours tracked, {} lost; {} propagation, {} iterations at most",
        field.contours.len(),
        edges.len(),
        field.detected,
        ef.detector(),
        field.corners.len() + field.lost,
        field.lost,
        ef.method(),
        field.max_iterations
    );
    if repeat > 1 {
        let stage = |k: usize| median(stages.iter().map(|s| s[k]).collect());
        println!(
            "median {:.3} ms over {repeat} runs (edge flow, {}): edges {:.3}, normal flow {:.3}, corners {:.3}, tracking {} corners {:.3}, propagation {:.3}",
            median(ms),
            ef.method(),
            stage(0),
            stage(1),
            stage(2),
            field.corners.len() + field.lost,
            stage(3),
            stage(4)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// FRAME0 in gray with each contour's edgels tinted, an arrow of the propagated flow every
/// fourth edgel (green) and of the tracked flow at each corner (red, with a ring).
fn draw_flow(
    img: &agv::perception::image::ImageF32,
    field: &agv::perception::flow::FlowField,
    scale: f32,
    path: &Path,
) -> Result<(), String> {
    let (w, h) = (img.width as u32, img.height as u32);
    let mut out = image::RgbImage::from_fn(w, h, |x, y| {
        let v = (img.get(x as usize, y as usize).clamp(0.0, 255.0) * 0.6) as u8;
        image::Rgb([v, v, v])
    });
    let mut put = |x: f32, y: f32, c: [u8; 3]| {
        let (x, y) = (x.round(), y.round());
        if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
            out.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    };
    let line = |put: &mut dyn FnMut(f32, f32, [u8; 3]), x: f32, y: f32, u: f32, v: f32, c| {
        let n = (u.hypot(v).ceil() as usize).clamp(1, 400);
        for k in 0..=n {
            let t = k as f32 / n as f32;
            put(x + t * u, y + t * v, c);
        }
        // The head: two short strokes back from the tip.
        let len = u.hypot(v);
        if len > 3.0 {
            let (dx, dy) = (u / len, v / len);
            for side in [-1.0f32, 1.0] {
                for k in 0..4 {
                    let s = k as f32;
                    put(
                        x + u - s * (dx + side * 0.5 * -dy),
                        y + v - s * (dy + side * 0.5 * dx),
                        c,
                    );
                }
            }
        }
    };
    for (c, fl) in field.contours.iter().zip(&field.edgels) {
        for e in &c.edgels {
            put(e.x, e.y, [80, 140, 255]);
        }
        for (e, f) in c.edgels.iter().zip(fl).step_by(4) {
            line(&mut put, e.x, e.y, f.u * scale, f.v * scale, [60, 230, 60]);
        }
    }
    for c in &field.corners {
        for k in 0..24 {
            let a = k as f32 * std::f32::consts::TAU / 24.0;
            put(c.x + 3.0 * a.cos(), c.y + 3.0 * a.sin(), [255, 40, 40]);
        }
        line(&mut put, c.x, c.y, c.u * scale, c.v * scale, [255, 60, 60]);
    }
    out.save(path)
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

fn corners_cmd(
    path: &Path,
    detector: &str,
    max: usize,
    json: Option<&Path>,
    repeat: usize,
    draw: Option<&Path>,
) -> Result<ExitCode, String> {
    if max == 0 || repeat == 0 {
        return Err("--max and --repeat must be at least 1".into());
    }
    let mut det = agv::perception::corners::by_name(detector, max).ok_or_else(|| {
        format!(
            "unknown detector `{detector}`; choose one of: {}",
            agv::perception::corners::DETECTORS.join(", ")
        )
    })?;
    let img = load_gray(path)?;
    let mut ms = Vec::with_capacity(repeat);
    let mut found = Vec::new();
    for _ in 0..repeat {
        let t = std::time::Instant::now();
        found = det.detect(&img);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let doc = serde_json::json!({ "corners": found.iter().map(|c| [c.x, c.y, c.score]).collect::<Vec<_>>() });
    match json {
        Some(p) => std::fs::write(p, doc.to_string())
            .map_err(|e| format!("{}: cannot write: {e}", p.display()))?,
        None => println!("{doc}"),
    }
    if let Some(p) = draw {
        draw_corners(&img, &found, p)?;
    }
    eprintln!(
        "{} corners by {} in {}x{}",
        found.len(),
        det.name(),
        img.width,
        img.height
    );
    if repeat > 1 {
        let fastest = ms.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "median {:.3} ms over {repeat} runs, fastest {fastest:.3} ms ({})",
            median(ms),
            det.name()
        );
    }
    Ok(ExitCode::SUCCESS)
}
