//! The closed loop: a fixed physics step, sensors every step, the stack at the control rate,
//! sim -> sensors -> stack -> command -> sim. Truth flows only into [`metrics`] and the recorder.

pub mod frames;
pub mod metrics;

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use re_sdk_types::components::TextLogLevel;

use crate::error::FileError;
use crate::math::Pose2;
use crate::nav::NavStatus;
use crate::record::{Recorder, TickRecord};
use crate::robot::RobotModel;
use crate::sensors::noise::{Noise, stream};
use crate::sensors::{BarcodeScanner, Encoders, Observation, StereoCamera, StereoCapture};
use crate::sim::Sim;
use crate::stack::Stack;
use crate::world::World;
pub use metrics::{Metrics, Verdict};

/// How to run one world.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub seed: u64,
    /// Stop after this many sim seconds (default: the scenario's deadline plus 5 s).
    pub max_time: Option<f64>,
    pub record: Option<PathBuf>,
    pub trajectory: Option<PathBuf>,
    /// Show a progress bar on stderr (for runs longer than a second).
    pub progress: bool,
    /// Set from outside (Ctrl-C) to end the run early; the recording is still finished.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Run without vision: the cameras are not rendered (unless recording) and the stack sees
    /// only the factory map, so it cannot detect unexpected obstacles. Much faster.
    pub blind: bool,
    /// Switch the camera model off: no noise, blur, vibration or calibration error.
    pub ideal_cameras: bool,
    /// The corner detector by name, over the world's `[perception] detector` and the robot
    /// file's.
    pub detector: Option<String>,
    /// The optic-flow scheme by name, or "off", over the robot file's `[perception] flow`.
    pub flow: Option<String>,
    /// The obstacle sources ("stereo", "droid" or "both"), over the world's and the robot
    /// file's `[perception] obstacle_sources`.
    pub obstacle_sources: Option<String>,
}

/// Receives every stereo frame of a run with its truth and the stack's estimate of the robot
/// pose at that moment (`agv render` writes them to disk). Returning false ends the run.
pub trait FrameSink {
    fn frame(
        &mut self,
        capture: &StereoCapture,
        estimate: &Pose2,
        truth: &Pose2,
    ) -> Result<bool, RunError>;
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{0}")]
    File(#[from] FileError),
    #[error("{0}")]
    Config(String),
    #[error("{0}")]
    Render(#[from] crate::render::RenderError),
}

/// One row of the trajectory, per control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    pub t: f64,
    pub truth: Pose2,
    pub estimate: Pose2,
}

#[derive(Debug, Clone)]
pub struct RunReport {
    pub world: String,
    pub seed: u64,
    pub metrics: Metrics,
    pub verdict: Verdict,
    pub trajectory: Vec<TrajectoryRow>,
    pub interrupted: bool,
    /// Set when the recording could not be finished; the run's results still stand.
    pub recording_error: Option<String>,
    /// Set when the run stopped early on an error; everything up to it is in the report, the
    /// recording and the trajectory.
    pub failure: Option<String>,
    pub vision: VisionSummary,
}

/// What the vision stage did over a run (from the stack's own counts; no truth).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VisionSummary {
    /// The corner detector, by name.
    pub detector: String,
    /// Stereo pairs processed.
    pub frames: u64,
    /// Mean corners per left image and verified matches per pair.
    pub mean_corners: f64,
    pub mean_matches: f64,
    /// Obstacle cells occupied at the end, and the most at any time.
    pub obstacle_cells: usize,
    pub max_obstacle_cells: usize,
    /// Centres of the occupied cells at the end (world metres).
    pub final_cells: Vec<[f64; 2]>,
    /// The optic-flow scheme ("off" without), the frames with a flow, and per frame the mean
    /// corners tracked, edgels, and share of edgels a corner's flow reached.
    pub flow: String,
    pub flow_frames: u64,
    pub mean_flow_corners: f64,
    pub mean_flow_edgels: f64,
    pub flow_reached: f64,
    /// A digest of every flow vector of the run (FNV-1a over their bits), for determinism.
    pub flow_digest: u64,
    /// Wall milliseconds per frame of the stereo stage (corners of both images, matching,
    /// triangulation) and of the flow stage, mean and largest: figures, not results.
    pub stereo_ms: [f64; 2],
    pub flow_ms: [f64; 2],
    /// Stereo pairs a second.
    pub camera_hz: f64,
    /// Mean wall milliseconds of the flow's steps: edges, normal flow, corners, tracking,
    /// propagation.
    pub flow_steps_ms: [f64; 5],
    /// The obstacle sources ("stereo", "droid" or "both").
    pub sources: String,
    /// Frames DROID ran on (localised), and per frame the mean points held, visible, matched
    /// and spawned, the surface's facets and drivable facets, and DROID's points that went to
    /// the obstacle layer as obstacles and as floor.
    pub droid_frames: u64,
    pub droid_points: f64,
    pub droid_visible: f64,
    pub droid_matched: f64,
    pub droid_spawned: f64,
    pub droid_facets: f64,
    pub droid_drivable: f64,
    pub droid_obstacle_points: f64,
    pub droid_floor_points: f64,
    /// Mean of the matched innovations' squared Mahalanobis distance (2 when consistent).
    pub droid_innovation: f64,
    /// A digest of every DROID point's state and covariance over the run, for determinism.
    pub droid_digest: u64,
    /// Wall milliseconds per frame of the DROID stage (with the surface), mean and largest.
    pub droid_ms: [f64; 2],
}

/// Ticks of the physics step per period of a rate, if it divides evenly.
fn steps_per(step_hz: f64, rate_hz: f64) -> Option<u64> {
    let n = step_hz / rate_hz;
    let r = n.round();
    ((n - r).abs() < 1e-9 && r >= 1.0).then_some(r as u64)
}

/// Run a world in closed loop.
pub fn run(world: &World, robot: &RobotModel, opts: &RunOptions) -> Result<RunReport, RunError> {
    run_with(world, robot, opts, None)
}

/// Run a world in closed loop, handing every stereo frame to `sink` (cameras are on when a sink
/// is given).
pub fn run_with(
    world: &World,
    robot: &RobotModel,
    opts: &RunOptions,
    mut sink: Option<&mut dyn FrameSink>,
) -> Result<RunReport, RunError> {
    // The vision stack's choices: the run's, else the world's, else the robot file's (detector
    // and obstacle sources; the flow has no world setting).
    let mut perception = robot.perception.clone();
    if let Some(d) = opts.detector.as_ref().or(world.detector.as_ref()) {
        if !crate::perception::corners::DETECTORS.contains(&d.as_str()) {
            return Err(RunError::Config(format!(
                "unknown corner detector `{d}`; use one of: {}",
                crate::perception::corners::DETECTORS.join(", ")
            )));
        }
        perception.detector = d.clone();
    }
    if let Some(f) = &opts.flow {
        if f != "off" && !crate::perception::flow::METHODS.contains(&f.as_str()) {
            return Err(RunError::Config(format!(
                "unknown optic-flow method `{f}`; use one of: {}, or off",
                crate::perception::flow::METHODS.join(", ")
            )));
        }
        perception.flow = (f != "off").then(|| f.clone());
    }
    match &opts.obstacle_sources {
        Some(o) => {
            perception.sources = crate::perception::ObstacleSources::by_name(o)
                .ok_or_else(|| RunError::Config(crate::perception::ObstacleSources::unknown(o)))?;
        }
        None => {
            if let Some(s) = world.obstacle_sources {
                perception.sources = s;
            }
        }
    }
    let tuned;
    let robot = if perception != robot.perception {
        let mut r = robot.clone();
        r.perception = perception;
        tuned = r;
        &tuned
    } else {
        robot
    };
    let control_every = steps_per(world.step_hz, robot.control.rate_hz).ok_or_else(|| {
        RunError::Config(format!(
            "the control rate {} Hz of {} does not divide the physics rate {} Hz of {}: choose rates whose ratio is a whole number",
            robot.control.rate_hz,
            robot.urdf_path.display(),
            world.step_hz,
            world.path.display()
        ))
    })?;
    let camera_every = steps_per(world.step_hz, robot.cameras.rate_hz).ok_or_else(|| {
        RunError::Config(format!(
            "the camera rate {} Hz does not divide the physics rate {} Hz of {}",
            robot.cameras.rate_hz,
            world.step_hz,
            world.path.display()
        ))
    })?;
    let limit = opts.max_time.unwrap_or(world.expect.within_s + 5.0);
    if !(limit.is_finite() && limit > 0.0) {
        return Err(RunError::Config(format!(
            "--max-time must be a positive number of seconds, got {limit}"
        )));
    }

    // Open the outputs first, so a bad path fails before any work is done.
    let mut traj_out = match &opts.trajectory {
        Some(p) => {
            let f = std::fs::File::create(p)
                .map_err(|e| FileError::new(p, format!("cannot write the trajectory: {e}")))?;
            let mut w = std::io::BufWriter::new(f);
            writeln!(w, "t,x_true,y_true,yaw_true,x_est,y_est,yaw_est")
                .map_err(|e| FileError::new(p, format!("cannot write the trajectory: {e}")))?;
            Some((p.clone(), w))
        }
        None => None,
    };
    let mut recorder = match &opts.record {
        Some(p) => Some(Recorder::create(p, world, opts.seed)?),
        None => None,
    };

    let mut sim = Sim::new(world, robot);
    let mut camera = if !opts.blind || opts.record.is_some() || sink.is_some() {
        Some(StereoCamera::new(
            world,
            robot,
            opts.seed,
            opts.ideal_cameras,
        )?)
    } else {
        None
    };
    let mut encoders = Encoders::new(robot, opts.seed);
    let mut scanner = BarcodeScanner::new(robot, &world.factory.targets, opts.seed);
    // The operator's guess of the start pose: the truth blurred by the world's guess sigma. It is
    // the only thing about the start the stack is told.
    let mut guess_noise = Noise::new(opts.seed, stream::START_GUESS);
    let guess = Pose2::new(
        world.start.x + world.guess_sigma[0] * guess_noise.gaussian(),
        world.start.y + world.guess_sigma[0] * guess_noise.gaussian(),
        world.start.yaw + world.guess_sigma[1] * guess_noise.gaussian(),
    );
    let mut stack = Stack::new(
        &world.factory,
        robot,
        &world.mission,
        guess,
        world.guess_sigma,
        world.step_hz,
    );
    if let Some(r) = recorder.as_mut() {
        r.world(world, robot, &sim.things);
        if let Some(c) = &camera {
            r.cameras(robot, &c.true_intrinsics);
        }
    }

    let mut metrics = metrics::Tracker::new(world);
    let mut obs = Observation::default();
    let mut trajectory = Vec::new();
    let wall = Instant::now();
    let total_steps = (limit / sim.dt).ceil() as u64;
    let mut bar: Option<indicatif::ProgressBar> = None;
    let mut final_since: Option<f64> = None;
    let mut interrupted = false;
    let mut last_status = stack.status().clone();
    let mut collisions_seen = 0usize;
    let scanner_pos = [
        robot.localiser.position.x,
        robot.localiser.position.y,
        robot.localiser.position.z,
    ];
    let mut traj_error: Option<FileError> = None;
    let mut interrupted_by_sink = false;
    let mut failure: Option<RunError> = None;
    let mut vision = VisionSummary {
        detector: robot.perception.detector.clone(),
        flow: robot
            .perception
            .flow
            .clone()
            .unwrap_or_else(|| "off".into()),
        flow_digest: 0xcbf2_9ce4_8422_2325,
        droid_digest: 0xcbf2_9ce4_8422_2325,
        sources: robot.perception.sources.name().into(),
        camera_hz: robot.cameras.rate_hz,
        ..VisionSummary::default()
    };
    let mut reached = (0usize, 0usize);
    let mut pending: Option<(crate::sensors::StereoCapture, Pose2)> = None;

    while sim.step_index() < total_steps {
        sim.step();
        obs.odometry.push(encoders.read(&sim));
        scanner.scan(&sim, &mut obs.bearings);
        if let Some(cam) = camera
            .as_mut()
            .filter(|_| sim.step_index().is_multiple_of(camera_every))
        {
            // A failure mid-run (the graphics device lost, a disk full) ends the loop but not
            // the run's outputs: the recording, the trajectory and the metrics so far are kept.
            let capture = match cam.capture(&sim, recorder.is_some() || sink.is_some()) {
                Ok(c) => c,
                Err(e) => {
                    failure = Some(e.into());
                    break;
                }
            };
            if let Some(r) = recorder.as_mut() {
                r.stereo(&capture);
            }
            if sink.is_some() {
                // Handed on after the tick that takes this pair, with the estimate that tick
                // places it with (before it, the estimate lags by a control period: 5 cm at
                // 1 m/s); the stack then gets a copy of the images.
                if !opts.blind {
                    obs.stereo = Some(capture.images.clone());
                }
                pending = Some((capture, sim.truth().pose));
            } else if !opts.blind {
                obs.stereo = Some(capture.images);
            }
        }
        if !sim.step_index().is_multiple_of(control_every) {
            continue;
        }
        obs.time = sim.time();
        let cmd = stack.tick(&obs);
        sim.set_wheel_speeds(cmd.left, cmd.right);
        if let (Some(s), Some((capture, truth))) = (sink.as_mut(), pending.take()) {
            match s.frame(&capture, &stack.estimate(), &truth) {
                Ok(more) => interrupted_by_sink = !more,
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            }
        }
        if interrupted_by_sink {
            break;
        }
        if let (Some(img), Some(v)) = (obs.stereo.as_ref(), stack.vision.last.as_ref())
            && v.step == img.step
        {
            vision.frames += 1;
            vision.mean_corners += v.frame.left_corners.len() as f64;
            vision.mean_matches += v.frame.matches.len() as f64;
            let ms = stack.vision.stage_ms;
            vision.stereo_ms[0] += ms[0];
            vision.stereo_ms[1] = vision.stereo_ms[1].max(ms[0]);
            if let Some(f) = &v.flow {
                vision.flow_frames += 1;
                vision.flow_ms[0] += ms[1];
                vision.flow_ms[1] = vision.flow_ms[1].max(ms[1]);
                vision.mean_flow_corners += f.corners.len() as f64;
                if let Some(ef) = &stack.vision.flow {
                    for (a, b) in vision.flow_steps_ms.iter_mut().zip(ef.stage_ms) {
                        *a += b;
                    }
                }
                let mut digest = |x: f32| {
                    for b in x.to_bits().to_le_bytes() {
                        vision.flow_digest =
                            (vision.flow_digest ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
                    }
                };
                for c in &f.corners {
                    digest(c.u);
                    digest(c.v);
                }
                for e in f.edgels.iter().flatten() {
                    digest(e.u);
                    digest(e.v);
                    reached.0 += usize::from(e.anchored);
                    reached.1 += 1;
                }
            }
            if let Some(d) = &v.droid {
                vision.droid_frames += 1;
                vision.droid_ms[0] += ms[2];
                vision.droid_ms[1] = vision.droid_ms[1].max(ms[2]);
                let st = &d.stats;
                vision.droid_points += st.points as f64;
                vision.droid_visible += st.visible as f64;
                vision.droid_matched += st.matched as f64;
                vision.droid_spawned += st.spawned as f64;
                vision.droid_innovation += st.mean_innovation;
                vision.droid_facets += d.surface.facets.len() as f64;
                vision.droid_drivable +=
                    d.surface.facets.iter().filter(|f| f.drivable).count() as f64;
                vision.droid_obstacle_points += d.obstacle_points as f64;
                vision.droid_floor_points += d.floor_points as f64;
                for t in &d.tracks {
                    for x in t.filter.x.iter().chain(t.filter.p.iter()) {
                        for b in x.to_bits().to_le_bytes() {
                            vision.droid_digest = (vision.droid_digest ^ b as u64)
                                .wrapping_mul(0x0000_0100_0000_01b3);
                        }
                    }
                }
            }
            if v.integration.marked + v.integration.cleared > 0 {
                vision.max_obstacle_cells = vision
                    .max_obstacle_cells
                    .max(stack.nav.map.obstacles.count());
            }
            if let Some(r) = recorder.as_mut() {
                let cells = stack.nav.map.obstacles.cells(&stack.nav.map.spec);
                r.vision(obs.time, v, &cells);
            }
        }

        // --- evaluation and recording only below: truth is read here and nowhere upstream ---
        let truth = sim.truth();
        let estimate = stack.estimate();
        let (clearance, _) = sim.clearance();
        metrics.tick(
            &truth,
            &estimate,
            stack.localised,
            clearance,
            stack.status(),
        );
        let row = TrajectoryRow {
            t: obs.time,
            truth: truth.pose,
            estimate,
        };
        if let Some((p, w)) = traj_out.as_mut() {
            let r = writeln!(
                w,
                "{:.3},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
                row.t,
                row.truth.x,
                row.truth.y,
                row.truth.yaw,
                row.estimate.x,
                row.estimate.y,
                row.estimate.yaw
            );
            if let Err(e) = r {
                traj_error.get_or_insert_with(|| {
                    FileError::new(p, format!("cannot write the trajectory: {e}"))
                });
            }
        }
        trajectory.push(row);
        if let Some(r) = recorder.as_mut() {
            let mut events = Vec::new();
            if *stack.status() != last_status {
                let text = match stack.status() {
                    NavStatus::Unreachable(why) => format!("goal unreachable: {why}"),
                    s => format!("status: {}", s.name()),
                };
                events.push((TextLogLevel::INFO.into(), text));
            }
            for c in &sim.collisions()[collisions_seen..] {
                events.push((
                    TextLogLevel::WARN.into(),
                    format!("collision with {} at {:.2} s", c.with, c.time),
                ));
            }
            if stack.nav.replanned {
                events.push((
                    TextLogLevel::DEBUG.into(),
                    format!(
                        "plan #{}: {:.1} m",
                        stack.nav.plans,
                        crate::nav::planner::length(&stack.nav.path)
                    ),
                ));
            }
            let targets = &world.factory.targets;
            let (sp, sy) = stack.ekf.sigmas();
            let tick = TickRecord {
                time: obs.time,
                truth: truth.pose,
                estimate,
                sigma_pos: sp,
                sigma_yaw: sy,
                bearings: obs
                    .bearings
                    .iter()
                    .filter_map(|b| {
                        targets
                            .iter()
                            .find(|t| t.id == b.id)
                            .map(|t| (b.bearing, [t.position[0], t.position[1], t.height]))
                    })
                    .collect(),
                path: stack.nav.replanned.then_some(stack.nav.path.as_slice()),
                movers: sim
                    .mover_poses()
                    .into_iter()
                    .map(|(i, p)| (sim.things[i].solid.clone(), p))
                    .collect(),
                speed: truth.linvel.xy().norm(),
                clearance,
                events,
            };
            r.tick(&tick, scanner_pos);
        }
        collisions_seen = sim.collisions().len();
        last_status = stack.status().clone();
        obs.odometry.clear();
        obs.bearings.clear();
        obs.stereo = None;

        if opts.progress && bar.is_none() && wall.elapsed().as_secs_f64() > 1.0 {
            let b = indicatif::ProgressBar::new(total_steps);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} sim {msg} [{bar:30}] {percent}% ({elapsed})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            bar = Some(b);
        }
        if let Some(b) = &bar {
            b.set_position(sim.step_index());
            b.set_message(format!("{:.1} s {}", sim.time(), stack.status().name()));
        }
        // Once the mission has ended, watch one more second to see the robot at rest.
        if stack.status().is_final() {
            let since = *final_since.get_or_insert(sim.time());
            if sim.time() - since >= 1.0 {
                break;
            }
        }
        if opts
            .interrupt
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst))
        {
            interrupted = true;
            break;
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let truth = sim.truth();
    let m = metrics.finish(
        &truth,
        sim.collisions(),
        sim.time(),
        wall_s,
        stack.nav.plans,
        stack.ekf.accepted,
        stack.ekf.rejected,
    );
    let mut verdict = metrics::verdict(world, &m, interrupted);
    if let Some(f) = &failure {
        verdict.pass = false;
        verdict
            .failures
            .insert(0, format!("the run stopped early: {f}"));
    }

    let mut recording_error = None;
    if let Some(r) = recorder
        && let Err(e) = r.finish(&m.summary(), &verdict.to_string())
    {
        recording_error = Some(e.to_string());
    }
    if let Some((p, mut w)) = traj_out
        && let Err(e) = w.flush()
    {
        traj_error
            .get_or_insert_with(|| FileError::new(&p, format!("cannot write the trajectory: {e}")));
    }
    if let Some(e) = traj_error {
        return Err(e.into());
    }
    if vision.frames > 0 {
        vision.mean_corners /= vision.frames as f64;
        vision.mean_matches /= vision.frames as f64;
        vision.stereo_ms[0] /= vision.frames as f64;
    }
    if vision.flow_frames > 0 {
        let n = vision.flow_frames as f64;
        vision.mean_flow_corners /= n;
        vision.mean_flow_edgels = reached.1 as f64 / n;
        vision.flow_reached = reached.0 as f64 / reached.1.max(1) as f64;
        vision.flow_ms[0] /= n;
        for a in &mut vision.flow_steps_ms {
            *a /= n;
        }
    }
    if vision.droid_frames > 0 {
        let n = vision.droid_frames as f64;
        for a in [
            &mut vision.droid_points,
            &mut vision.droid_visible,
            &mut vision.droid_matched,
            &mut vision.droid_spawned,
            &mut vision.droid_innovation,
            &mut vision.droid_facets,
            &mut vision.droid_drivable,
            &mut vision.droid_obstacle_points,
            &mut vision.droid_floor_points,
        ] {
            *a /= n;
        }
        vision.droid_ms[0] /= n;
    }
    vision.obstacle_cells = stack.nav.map.obstacles.count();
    vision.final_cells = stack.nav.map.obstacles.cells(&stack.nav.map.spec);
    Ok(RunReport {
        vision,
        world: world.name.clone(),
        seed: opts.seed,
        metrics: m,
        verdict,
        trajectory,
        interrupted,
        recording_error,
        failure: failure.map(|f| f.to_string()),
    })
}
