//! The closed loop: a fixed physics step, sensors every step, the stack at the control rate,
//! sim -> sensors -> stack -> command -> sim. Truth flows only into [`metrics`] and the recorder.

pub mod frames;
pub mod live;
pub mod metrics;
pub mod movers;
pub mod placement;
pub mod reach;
pub mod safety;
pub mod scenarios;
pub mod selfcal;

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use re_sdk_types::components::TextLogLevel;

use crate::error::FileError;
use crate::math::Pose2;
use crate::nav::NavStatus;
use crate::nav::reflex::ReflexState;
use crate::observation::Observation;
use crate::record::{Recorder, TickRecord};
use crate::robot::{Robot, RobotModel};
use crate::sensors::noise::{Noise, stream};
use crate::sensors::{BarcodeScanner, Encoders, StereoCamera, StereoCapture};
use crate::sim::Sim;
use crate::stack::{Stack, TickReport};
use crate::world::World;
pub use metrics::{Metrics, Outcome, TrueReach, Verdict};
pub use scenarios::{ScenarioResult, ScenarioTable, SeedRange, scenarios};

/// How to run one world.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Seed of every random source of the run (sensor noise, start-pose guess); same seed, same run.
    pub seed: u64,
    /// Stop after this many sim seconds (default: the scenario's deadline plus 5 s).
    pub max_time: Option<f64>,
    /// Write a rerun recording (`.rrd`) of the run to this path.
    pub record: Option<PathBuf>,
    /// How much of each frame the recording keeps.
    pub record_detail: crate::record::Detail,
    /// Write the trajectory (one [`TrajectoryRow`] per control tick) as CSV to this path.
    pub trajectory: Option<PathBuf>,
    /// Show a progress bar on stderr (for runs longer than a second).
    pub progress: bool,
    /// Set from outside (Ctrl-C) to end the run early; the recording is still finished.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Run without vision: the cameras are not rendered (unless recording) and the stack sees
    /// only the factory map, so it cannot detect unexpected obstacles. Much faster.
    pub blind: bool,
    /// Render and degrade every pair as with vision on, but hand none to the stack, which drives
    /// on the factory map (`agv run --perception off`): the simulator and the cameras alone,
    /// to time against other simulators.
    pub perception_off: bool,
    /// Switch the camera model off: no noise, blur, vibration or calibration error.
    pub ideal_cameras: bool,
    /// The corner detector, over the world's `[perception] detector` and the robot file's.
    pub detector: Option<crate::perception::corners::DetectorKind>,
    /// The optic-flow scheme (`Some(None)`: flow off), over the robot file's
    /// `[perception] flow`.
    pub flow: Option<Option<crate::perception::flow::FlowMethod>>,
    /// The obstacle sources, over the world's and the robot file's
    /// `[perception] obstacle_sources`.
    pub obstacle_sources: Option<crate::perception::ObstacleSources>,
}

/// The truth at one capture, kept until its frame comes back from the vision to be judged.
struct Capture {
    /// The physics step it was taken at.
    step: u64,
    /// Where the left camera truly was (world, metres).
    eye: nalgebra::Vector3<f64>,
    /// The robot's true pose.
    pose: Pose2,
    /// Where the movers were.
    scene: crate::sim::Scene,
}

/// Receives every stereo frame of a run with its truth and the stack's estimate of the robot
/// pose at that moment (`agv render` writes them to disk). Returning false ends the run.
pub trait FrameSink {
    /// Called once per stereo pair with the capture, the stack's pose estimate and the true pose
    /// (both world frame) at its capture time; return `Ok(false)` to end the run.
    fn frame(
        &mut self,
        capture: &StereoCapture,
        estimate: &Pose2,
        truth: &Pose2,
    ) -> Result<bool, RunError>;
}

#[derive(Debug, thiserror::Error)]
/// Why a run could not be set up or had to stop.
pub enum RunError {
    #[error("{0}")]
    /// A robot or world file (or an output file) could not be read, parsed or written.
    File(#[from] FileError),
    #[error("{0}")]
    /// The run's options do not fit together or name something unknown.
    Config(String),
    #[error("{0}")]
    /// The GPU renderer of the cameras failed.
    Render(#[from] crate::render::RenderError),
}

/// One row of the trajectory, per control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    /// Sim time of the tick, seconds.
    pub t: f64,
    /// The robot's true pose in the world frame.
    pub truth: Pose2,
    /// The stack's estimate of the pose, world frame.
    pub estimate: Pose2,
}

#[derive(Debug, Clone)]
/// Everything a run produced: its metrics, the verdict against the world's expectations, the
/// trajectory and the vision stage's summary.
pub struct RunReport {
    /// Name of the world that ran.
    pub world: String,
    /// The seed the run used.
    pub seed: u64,
    /// Truth-based measurements of the run (errors, clearance, collisions, time to goal).
    pub metrics: Metrics,
    /// Pass or fail against the world's `[expect]`, with reasons.
    pub verdict: Verdict,
    /// Truth and estimate at every control tick.
    pub trajectory: Vec<TrajectoryRow>,
    /// The run was ended early from outside (Ctrl-C); the verdict covers what ran.
    pub interrupted: bool,
    /// Set when the recording could not be finished; the run's results still stand.
    pub recording_error: Option<String>,
    /// Set when the run stopped early on an error; everything up to it is in the report, the
    /// recording and the trajectory.
    pub failure: Option<String>,
    /// What the vision stage did over the run.
    pub vision: VisionSummary,
    /// The collision monitor scored on truth.
    pub monitor: safety::MonitorScore,
    /// Where perception placed its obstacle points, against the true surfaces.
    pub placement: placement::PlacementScore,
    /// The rectification's self-calibration against the true rig.
    pub calibration: selfcal::CalibrationScore,
    /// The stack's moving objects scored against the movers' truth.
    pub detection: movers::DetectionScore,
    /// What the navigator and the localiser did about trouble over the run (their own word).
    pub nav: NavSummary,
    /// Stereo pairs the cameras rendered and degraded (whether or not the stack was handed
    /// them).
    pub captures: u64,
}

/// What the navigator and the localiser did about trouble over a run (the stack's own counts).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NavSummary {
    /// Recovery rounds started.
    pub recovery_rounds: u32,
    /// Times the localiser found itself lost and re-localised.
    pub relocalisations: u32,
    /// Control ticks on which the navigator yielded to a moving object (pulled aside for one
    /// included).
    pub yield_ticks: u64,
    /// Times the navigator pulled aside for something that came head-on.
    pub pull_asides: u32,
    /// Every event the stack logged (recovery rounds, loss and re-localisation), with its time.
    pub events: Vec<(f64, String)>,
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
    /// Mean verified stereo matches per pair.
    pub mean_matches: f64,
    /// Obstacle cells occupied at the end, and the most at any time.
    pub obstacle_cells: usize,
    /// Most obstacle cells occupied at any time.
    pub max_obstacle_cells: usize,
    /// Centres of the occupied cells at the end (world metres).
    pub final_cells: Vec<[f64; 2]>,
    /// Centres of the cells in the shadow of perceived obstacles at the end (world metres).
    pub final_shadow: Vec<[f64; 2]>,
    /// Centres of the occupied cells when the layer held the most (the first such time).
    pub peak_cells: Vec<[f64; 2]>,
    /// The optic-flow scheme ("off" without), the frames with a flow, and per frame the mean
    /// corners tracked, edgels, and share of edgels a corner's flow reached.
    pub flow: String,
    /// Frames that had a flow result.
    pub flow_frames: u64,
    /// Mean corners tracked by the flow per frame.
    pub mean_flow_corners: f64,
    /// Mean edgels per frame.
    pub mean_flow_edgels: f64,
    /// Mean share (0..1) of edgels that a corner's flow reached.
    pub flow_reached: f64,
    /// A digest of every flow vector of the run (FNV-1a over their bits), for determinism.
    pub flow_digest: u64,
    /// Wall milliseconds per frame of the stereo stage (corners of both images, matching,
    /// triangulation): figures, not results.
    pub stereo_ms: StageFigure,
    /// Wall milliseconds per frame of the flow stage.
    pub flow_ms: StageFigure,
    /// Processor milliseconds per frame of the flow's thread, over the frames whose time the
    /// system told (`flow_cpu_frames`; none off Linux).
    pub flow_cpu_ms: StageFigure,
    /// Frames in `flow_cpu_ms`.
    pub flow_cpu_frames: u64,
    /// Stereo pairs a second.
    pub camera_hz: f64,
    /// Stack ticks per second (for turning tick counts into seconds).
    pub control_hz: f64,
    /// Mean wall milliseconds of the flow's steps.
    pub flow_steps_ms: crate::perception::flow::FlowStepTimes,
    /// The obstacle sources ("stereo", "droid" or "both").
    pub sources: String,
    /// Frames DROID ran on (localised), and per frame the mean points held, visible, matched
    /// and spawned, the surface's facets and drivable facets, and DROID's points that went to
    /// the obstacle layer as obstacles and as floor.
    pub droid_frames: u64,
    /// Mean DROID points held per frame.
    pub droid_points: f64,
    /// Mean DROID points in view per frame.
    pub droid_visible: f64,
    /// Mean DROID points matched per frame.
    pub droid_matched: f64,
    /// Mean DROID points spawned per frame.
    pub droid_spawned: f64,
    /// Mean facets of the DROID surface per frame.
    pub droid_facets: f64,
    /// Mean drivable facets of the DROID surface per frame.
    pub droid_drivable: f64,
    /// Mean DROID points per frame sent to the obstacle layer as obstacle points.
    pub droid_obstacle_points: f64,
    /// Mean DROID points per frame sent to the obstacle layer as floor points.
    pub droid_floor_points: f64,
    /// Mean of the matched innovations' squared Mahalanobis distance (2 when consistent).
    pub droid_innovation: f64,
    /// A digest of every DROID point's state and covariance over the run, for determinism.
    pub droid_digest: u64,
    /// Wall milliseconds per frame of the DROID stage (with the surface).
    pub droid_ms: StageFigure,
    /// Frames the time to contact ran on.
    pub ttc_frames: u64,
    /// Mean coplanar groups and closed contours with a time to contact, a frame.
    pub mean_ttc_regions: f64,
    /// Wall milliseconds per frame of the time-to-contact stage (on top of the flow).
    pub ttc_ms: StageFigure,
    /// Frames with a surface approaching ahead (before the navigator's test against the path).
    pub sighting_frames: u64,
    /// Frames the observables pipeline ran on.
    pub observables_frames: u64,
    /// Wall milliseconds per frame of the observables pipeline.
    pub observables_ms: StageFigure,
    /// Mean floor inliers a frame (of the frames with a floor fitted).
    pub observables_floor_inliers: f64,
    /// Frames the floor could be fitted on.
    pub observables_floor_frames: u64,
    /// Mean points a frame placed as obstacles, and as floor.
    pub observables_obstacle_points: f64,
    /// ...
    pub observables_floor_points: f64,
    /// The disparity at infinity at the end of the run, pixels.
    pub observables_infinity: f64,
    /// The scale f·B the corners' τ · v agreed on at the end of the run, pixel metres.
    pub observables_scale: Option<f64>,
    /// The floor in disparity space at the end of the run (d = a u + b v + c): a, b, c.
    pub observables_floor: Option<[f64; 3]>,
    /// A digest of every placed observables point over the run, for determinism.
    pub observables_digest: u64,
    /// Times the time-to-contact reflex fired.
    pub reflex_fired: u32,
    /// Control ticks the reflex braked or held the robot.
    pub reflex_ticks: u64,
}

/// A stage's wall time per frame over a run: figures, not results.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageFigure {
    /// Mean milliseconds (a sum until the run ends).
    pub mean: f64,
    /// Largest milliseconds.
    pub max: f64,
}

impl StageFigure {
    fn add(&mut self, ms: f64) {
        self.mean += ms;
        self.max = self.max.max(ms);
    }
}

/// The navigation software the loop drives: the real [`Stack`], or a test double wrapped round
/// it (a navigator that lies about its status must still be judged on truth).
pub trait Autonomy {
    /// Run one control tick on the observation and say what was commanded and why.
    fn tick(&mut self, obs: &Observation) -> TickReport;
    /// At the end of the run: the pairs still being processed, finished (their evidence never
    /// reached the map), so that every pair taken is counted and judged.
    fn drain(&mut self) -> Vec<crate::stack::VisionFrame> {
        Vec::new()
    }
    /// The real stack inside, for what only a live view asks of it (its costmap, its
    /// covariance, a new goal); None for a double that has none.
    fn stack(&mut self) -> Option<&mut Stack> {
        None
    }
}

impl Autonomy for Stack {
    fn tick(&mut self, obs: &Observation) -> TickReport {
        Stack::tick(self, obs)
    }
    fn drain(&mut self) -> Vec<crate::stack::VisionFrame> {
        Stack::drain(self)
    }
    fn stack(&mut self) -> Option<&mut Stack> {
        Some(self)
    }
}

/// Ticks of the physics step per period of a rate, if it divides evenly.
fn steps_per(step_hz: f64, rate_hz: f64) -> Option<u64> {
    let n = step_hz / rate_hz;
    let r = n.round();
    ((n - r).abs() < 1e-9 && r >= 1.0).then_some(r as u64)
}

/// Run a world in closed loop.
pub fn run(world: &World, robot: &Robot, opts: &RunOptions) -> Result<RunReport, RunError> {
    run_with(world, robot, opts, None)
}

/// Run a world in closed loop, handing every stereo frame to `sink` (cameras are on when a sink
/// is given).
pub fn run_with(
    world: &World,
    robot: &Robot,
    opts: &RunOptions,
    sink: Option<&mut dyn FrameSink>,
) -> Result<RunReport, RunError> {
    run_with_autonomy(world, robot, opts, sink, &|s| Box::new(s))
}

/// Run a world in closed loop with the stack wrapped by `wrap` (for test doubles).
pub fn run_with_autonomy(
    world: &World,
    robot: &Robot,
    opts: &RunOptions,
    sink: Option<&mut dyn FrameSink>,
    wrap: &dyn Fn(Stack) -> Box<dyn Autonomy>,
) -> Result<RunReport, RunError> {
    let robot = resolve_perception(world, robot, opts);
    let mut run = Loop::new(world, robot, opts, sink, wrap)?;
    let failure = run.drive();
    run.finish(failure)
}

/// The vision stack's choices: the run's, else the world's, else the robot file's (detector
/// and obstacle sources; the flow has no world setting).
fn resolve_perception(world: &World, robot: &Robot, opts: &RunOptions) -> Robot {
    let mut robot = robot.clone();
    let perception = &mut robot.perception;
    if let Some(d) = opts.detector.or(world.detector) {
        perception.detector = d;
    }
    if let Some(f) = opts.flow {
        perception.flow = f;
    }
    if let Some(s) = opts.obstacle_sources.or(world.obstacle_sources) {
        perception.sources = s;
    }
    if let Some(on) = world.reflex {
        robot.model.reflex.enabled = on;
    }
    if let Some(m) = world.footprint {
        robot.model.planner = m;
    }
    robot
}

/// One closed-loop run in progress: the simulation and its sensors, the stack, and everything
/// that scores and records it.
struct Loop<'s> {
    world: World,
    robot: Robot,
    opts: RunOptions,
    sink: Option<&'s mut dyn FrameSink>,
    sim: Sim,
    camera: Option<StereoCamera>,
    encoders: Encoders,
    scanner: BarcodeScanner,
    stack: Box<dyn Autonomy>,
    control_every: u64,
    camera_every: u64,
    total_steps: u64,
    recorder: Option<Recorder>,
    traj_out: Option<(PathBuf, std::io::BufWriter<std::fs::File>)>,
    traj_error: Option<FileError>,
    metrics: metrics::Tracker,
    tally: VisionTally,
    safety: safety::MonitorTruth,
    placement: placement::PlacementScore,
    calibration: selfcal::CalibrationScore,
    /// Stereo pairs rendered.
    captures: u64,
    /// The truth at the last captures, to judge their frames by when they come back.
    capture_cams: std::collections::VecDeque<Capture>,
    detection: movers::DetectionScore,
    nav: NavSummary,
    trajectory: Vec<TrajectoryRow>,
    obs: Observation,
    /// A pair for the sink, with the true pose at its capture, handed on after the tick.
    pending: Option<(StereoCapture, Pose2)>,
    /// Keep a copy of the last pair's degraded images (a live view shows them).
    keep_pair: bool,
    last_pair: Option<crate::observation::StereoImages>,
    last_status: NavStatus,
    collisions_seen: usize,
    obstacle_cells: Vec<[f64; 2]>,
    shadow_cells: Vec<[f64; 2]>,
    last: Option<TickReport>,
    interrupted: bool,
    wall: Instant,
    bar: Option<indicatif::ProgressBar>,
}

impl<'s> Loop<'s> {
    /// Check the rates, open the outputs (so a bad path fails before any work is done), build
    /// the simulation, the sensors and the stack.
    fn new(
        world: &World,
        robot: Robot,
        opts: &RunOptions,
        sink: Option<&'s mut dyn FrameSink>,
        wrap: &dyn Fn(Stack) -> Box<dyn Autonomy>,
    ) -> Result<Loop<'s>, RunError> {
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
        if robot.perception.sources.observables && robot.perception.flow.is_none() {
            return Err(RunError::Config(format!(
                "the obstacle source `observables` follows corners with the optic flow, which is off (`[perception] flow = \"off\"` for {}, or --flow off): turn the flow on or choose other sources",
                robot.urdf_path.display()
            )));
        }
        // Long enough past the deadline for the truth-judged holds to finish.
        let limit = opts
            .max_time
            .unwrap_or(world.expect.within_s + metrics::REST_HOLD + 3.0);
        if !(limit.is_finite() && limit > 0.0) {
            return Err(RunError::Config(format!(
                "--max-time must be a positive number of seconds, got {limit}"
            )));
        }
        let traj_out = match &opts.trajectory {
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
            Some(p) => Some(Recorder::create(p, world, opts.seed, opts.record_detail)?),
            None => None,
        };
        let sim = Sim::new(world, &robot);
        let camera = if !opts.blind || opts.record.is_some() || sink.is_some() {
            Some(StereoCamera::new(
                world,
                &robot,
                opts.seed,
                opts.ideal_cameras,
            )?)
        } else {
            None
        };
        // The operator's guess of the start pose: the truth blurred by the world's guess sigma.
        // It is the only thing about the start the stack is told.
        let mut guess_noise = Noise::new(opts.seed, stream::START_GUESS);
        let guess = Pose2::new(
            world.start.x + world.guess_sigma[0] * guess_noise.gaussian(),
            world.start.y + world.guess_sigma[0] * guess_noise.gaussian(),
            world.start.yaw + world.guess_sigma[1] * guess_noise.gaussian(),
        );
        let stack = wrap(Stack::new(
            &world.factory,
            &robot.model,
            &world.mission,
            guess,
            world.guess_sigma,
            world.step_hz,
        ));
        if let Some(r) = recorder.as_mut() {
            r.world(world, &robot, &sim.things);
            if let Some(c) = &camera {
                r.cameras(&robot, &c.true_intrinsics);
            }
        }
        Ok(Loop {
            world: world.clone(),
            opts: opts.clone(),
            sink,
            total_steps: (limit / sim.dt).ceil() as u64,
            sim,
            camera,
            encoders: Encoders::new(&robot, opts.seed),
            scanner: BarcodeScanner::new(&robot, &world.factory.targets, opts.seed),
            stack,
            control_every,
            camera_every,
            recorder,
            traj_out,
            traj_error: None,
            metrics: metrics::Tracker::new(world),
            tally: VisionTally::new(&robot),
            safety: safety::MonitorTruth::new(robot.safety.clone(), robot.footprint()),
            placement: placement::PlacementScore::default(),
            calibration: selfcal::CalibrationScore::new(
                robot.truth.camera_model.right_rotation_error,
            ),
            capture_cams: std::collections::VecDeque::new(),
            captures: 0,
            nav: NavSummary::default(),
            detection: movers::DetectionScore::default(),
            trajectory: Vec::new(),
            obs: Observation::default(),
            pending: None,
            keep_pair: false,
            last_pair: None,
            last_status: NavStatus::Localising,
            collisions_seen: 0,
            obstacle_cells: Vec::new(),
            shadow_cells: Vec::new(),
            last: None,
            interrupted: false,
            wall: Instant::now(),
            bar: None,
            robot,
        })
    }

    /// Step until the run settles, the time limit, an interruption, or a failure (returned:
    /// everything up to it is kept).
    fn drive(&mut self) -> Option<RunError> {
        self.wall = Instant::now();
        while self.sim.step_index() < self.total_steps {
            match self.step() {
                Ok(true) => {}
                Ok(false) => break,
                Err(e) => return Some(e),
            }
        }
        // A pair still rendering (one nobody reads) is finished as every other was.
        match self.camera.as_mut().map(StereoCamera::finish) {
            Some(Ok(Some(_))) => self.captures += 1,
            Some(Err(e)) => return Some(e.into()),
            _ => {}
        }
        None
    }

    /// One physics step, with the sensors, and at the control rate the stack and the scoring.
    /// False when the run is over.
    fn step(&mut self) -> Result<bool, RunError> {
        self.sim.step();
        self.obs.odometry.push(self.encoders.read(&self.sim));
        self.scanner.scan(&self.sim, &mut self.obs.bearings);
        if self.sim.step_index().is_multiple_of(self.camera_every) {
            self.capture()?;
        }
        if !self.sim.step_index().is_multiple_of(self.control_every) {
            return Ok(true);
        }
        self.obs.time = self.sim.time();
        let report = self.stack.tick(&self.obs);
        self.sim
            .set_wheel_speeds(report.command.left, report.command.right);
        if let (Some(s), Some((capture, truth))) = (self.sink.as_mut(), self.pending.take())
            && !s.frame(&capture, &report.estimate, &truth)?
        {
            return Ok(false);
        }
        self.tally.add(&report);
        if let Some(c) = &report.obstacle_cells {
            self.obstacle_cells.clone_from(c);
        }
        if let Some(c) = &report.shadow_cells {
            self.shadow_cells.clone_from(c);
        }
        if let Some(r) = self.recorder.as_mut() {
            for v in &report.vision {
                // Logged at the pair's capture time, over its images; the map as it is now.
                r.vision(v.step as f64 / self.world.step_hz, v);
            }
            if report.obstacle_cells.is_some() || !report.vision.is_empty() {
                r.obstacles(self.obs.time, &self.obstacle_cells, &self.shadow_cells);
            }
        }
        self.score(&report);
        self.last_status = report.status.clone();
        self.last = Some(report);
        self.obs.odometry.clear();
        self.obs.bearings.clear();
        self.obs.stereo = None;
        self.progress();
        if self.metrics.settled() {
            return Ok(false);
        }
        if self
            .opts
            .interrupt
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst))
        {
            self.interrupted = true;
            return Ok(false);
        }
        Ok(true)
    }

    /// Render and degrade a stereo pair (when the cameras are on), record it, hand it to the
    /// stack's observation and the sink. A failure (the graphics device lost, a disk full) ends
    /// the loop but not the run's outputs.
    fn capture(&mut self) -> Result<(), RunError> {
        let keep = self.recorder.is_some() || self.sink.is_some();
        let Some(cam) = self.camera.as_mut() else {
            return Ok(());
        };
        let handed = !self.opts.blind && !self.opts.perception_off;
        if !handed && !keep && !self.keep_pair {
            // Nobody reads this pair before the next one (`--perception off` or `--blind`, no
            // recording): it renders while the simulation goes on, and is finished (read back
            // and degraded, as every pair is) when the next is exposed or the run ends.
            if cam.finish()?.is_some() {
                self.captures += 1;
            }
            cam.begin(&self.sim, false)?;
            return Ok(());
        }
        let capture = cam.capture(&self.sim, keep)?;
        self.captures += 1;
        // The truth at the capture of a pair the stack is handed, to judge its frame by when it
        // comes back (after the latency, in order; taken off then).
        if handed {
            self.capture_cams.push_back(Capture {
                step: capture.images.step,
                eye: capture.left_from_world.inverse().translation.vector,
                pose: self.sim.truth().pose,
                scene: self.sim.scene(),
            });
        }
        if let Some(r) = self.recorder.as_mut() {
            r.stereo(&capture);
        }
        if self.keep_pair {
            self.last_pair = Some(capture.images.clone());
        }
        if self.sink.is_some() {
            // Handed on after the tick that takes this pair, with the estimate that tick
            // places it with (before it, the estimate lags by a control period: 5 cm at
            // 1 m/s); the stack then gets a copy of the images.
            if handed {
                self.obs.stereo = Some(capture.images.clone());
            }
            self.pending = Some((capture, self.sim.truth().pose));
        } else if handed {
            self.obs.stereo = Some(capture.images);
        }
        Ok(())
    }

    /// Judge processed frames against the truth at their capture: where each placed point is
    /// from the true surfaces, the self-calibration, what moves.
    fn judge_vision(&mut self, frames: &[crate::stack::VisionFrame]) {
        for v in frames {
            // Judged at the pair's capture: where the robot and the movers truly were then.
            let captured = v.step as f64 / self.world.step_hz;
            if let Some(e) = v.frame.rectification.as_ref() {
                self.calibration.frame(captured, e);
            }
            // Frames come back in the order they were taken; a pair that gave none (a malformed
            // one, or one the next overwrote before a tick) leaves its capture behind.
            while self.capture_cams.front().is_some_and(|c| c.step < v.step) {
                self.capture_cams.pop_front();
            }
            let Some(c) = self.capture_cams.pop_front_if(|c| c.step == v.step) else {
                continue;
            };
            let (eye, o) = (c.eye, &self.robot.perception.obstacles);
            let cam = v.world_from_left.translation.vector;
            for p in &v.placed {
                let range = (p[0] - cam.x).hypot(p[1] - cam.y);
                if p[2] >= o.min_height && p[2] <= o.max_height && range <= o.max_range {
                    // Along the ray from where the camera truly was through the point: how far
                    // the first true surface is from where the point was put.
                    let q = nalgebra::Vector3::new(p[0], p[1], p[2]);
                    let r = (q - eye).norm();
                    let along = self
                        .sim
                        .ray_hit_in(
                            &c.scene,
                            eye,
                            eye + (q - eye) * ((2.0 * r + 1.0) / r.max(1e-9)),
                        )
                        .map(|hit| (hit - r).abs());
                    let nearest = self.sim.surface_distance_in(&c.scene, *p);
                    self.placement.add(along.unwrap_or(nearest), nearest);
                }
            }
            if let Some(seg) = &v.motion {
                self.detection.frame(
                    &c.pose,
                    &self.world.movers,
                    captured,
                    v.frame_dt,
                    &seg.objects,
                    &v.objects,
                );
            }
        }
    }

    /// Evaluation and recording only: truth is read here and nowhere upstream.
    fn score(&mut self, report: &TickReport) {
        let truth = self.sim.truth();
        let estimate = report.estimate;
        let (clearance, _) = self.sim.clearance();
        let unknown: Vec<crate::world::Solid> = self
            .world
            .unexpected
            .iter()
            .cloned()
            .chain(
                self.sim
                    .mover_poses()
                    .into_iter()
                    .map(|(i, p)| crate::world::Solid {
                        center: [p.x, p.y, self.sim.things[i].solid.center[2]],
                        yaw: p.yaw,
                        ..self.sim.things[i].solid.clone()
                    }),
            )
            .collect();
        let forward = truth.linvel.x * truth.pose.yaw.cos() + truth.linvel.y * truth.pose.yaw.sin();
        self.safety.tick(
            self.obs.time,
            &truth.pose,
            forward,
            &unknown,
            report.monitor.zone,
            report.localised,
        );
        if report.yielding {
            self.nav.yield_ticks += 1;
        }
        for e in &report.events {
            if e.starts_with("recovery round") && e.contains(" of ") {
                self.nav.recovery_rounds += 1;
            } else if e.starts_with("re-localised") {
                self.nav.relocalisations += 1;
            } else if e.starts_with("pulling aside") {
                self.nav.pull_asides += 1;
            }
        }
        self.nav
            .events
            .extend(report.events.iter().map(|e| (self.obs.time, e.clone())));
        self.judge_vision(&report.vision);
        self.metrics.tick(
            &truth,
            &estimate,
            report.localised,
            clearance,
            &report.status,
        );
        let row = TrajectoryRow {
            t: self.obs.time,
            truth: truth.pose,
            estimate,
        };
        if let Some((p, w)) = self.traj_out.as_mut() {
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
                self.traj_error.get_or_insert_with(|| {
                    FileError::new(p, format!("cannot write the trajectory: {e}"))
                });
            }
        }
        self.trajectory.push(row);
        if let Some(r) = self.recorder.as_mut() {
            let mut events = Vec::new();
            if report.status != self.last_status {
                let text = match &report.status {
                    NavStatus::Unreachable(why) => format!("goal unreachable: {why}"),
                    s => format!("status: {}", s.name()),
                };
                events.push((TextLogLevel::INFO.into(), text));
            }
            for c in &self.sim.collisions()[self.collisions_seen..] {
                events.push((
                    TextLogLevel::WARN.into(),
                    format!("collision with {} at {:.2} s", c.with, c.time),
                ));
            }
            let (reflex, fired) = report.reflex;
            let was = self.last.as_ref().map(|l| l.reflex.0.name());
            if was.is_some_and(|w| w != reflex.name()) {
                let text = match reflex {
                    ReflexState::Braking { .. } => format!(
                        "reflex #{fired}: braking for a surface approaching in the corridor"
                    ),
                    ReflexState::Holding { .. } => "reflex: holding short of the surface".into(),
                    ReflexState::Idle => "reflex: released".into(),
                };
                events.push((TextLogLevel::WARN.into(), text));
            }
            let was = self.last.as_ref().map(|l| l.monitor.zone);
            if was.is_some_and(|w| w != report.monitor.zone) {
                events.push((
                    TextLogLevel::DEBUG.into(),
                    format!(
                        "collision monitor: {} ({} points)",
                        report.monitor.zone.name(),
                        report.monitor.points
                    ),
                ));
            }
            for e in &report.events {
                events.push((TextLogLevel::WARN.into(), e.clone()));
            }
            if let Some(p) = &report.new_plan {
                events.push((
                    TextLogLevel::DEBUG.into(),
                    format!(
                        "plan #{}: {:.1} m",
                        report.plans,
                        crate::nav::planner::length(p)
                    ),
                ));
            }
            let targets = &self.world.factory.targets;
            let l = &self.robot.localiser.position;
            let tick = TickRecord {
                time: self.obs.time,
                truth: truth.pose,
                estimate,
                sigma_pos: report.sigma_pos,
                sigma_yaw: report.sigma_yaw,
                bearings: self
                    .obs
                    .bearings
                    .iter()
                    .filter_map(|b| {
                        targets
                            .iter()
                            .find(|t| t.id == b.id)
                            .map(|t| (b.bearing, [t.position[0], t.position[1], t.height]))
                    })
                    .collect(),
                path: report.new_plan.as_deref(),
                movers: self
                    .sim
                    .mover_poses()
                    .into_iter()
                    .map(|(i, p)| (self.sim.things[i].solid.clone(), p))
                    .collect(),
                speed: truth.linvel.xy().norm(),
                clearance,
                reflex,
                monitor: report.monitor.zone,
                yielding: report.yielding,
                events,
            };
            r.tick(&tick, [l.x, l.y, l.z]);
        }
        self.collisions_seen = self.sim.collisions().len();
    }

    fn progress(&mut self) {
        if !self.opts.progress {
            return;
        }
        if self.bar.is_none() && self.wall.elapsed().as_secs_f64() > 1.0 {
            let b = indicatif::ProgressBar::new(self.total_steps);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} sim {msg} [{bar:30}] {percent}% ({elapsed})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            self.bar = Some(b);
        }
        if let Some(b) = &self.bar {
            b.set_position(self.sim.step_index());
            b.set_message(format!(
                "{:.1} s {}",
                self.sim.time(),
                self.last_status.name()
            ));
        }
    }

    /// The truth searches (the shortest path for the efficiency; from where the robot stopped,
    /// if the stack gave up), the metrics and the verdict; the recording and the trajectory
    /// finished.
    fn finish(mut self, failure: Option<RunError>) -> Result<RunReport, RunError> {
        let rest = self.stack.drain();
        for v in &rest {
            self.tally.frame(v);
            if let Some(r) = self.recorder.as_mut() {
                r.vision(v.step as f64 / self.world.step_hz, v);
            }
        }
        self.judge_vision(&rest);
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        let wall_s = self.wall.elapsed().as_secs_f64();
        let truth = self.sim.truth();
        let foot = reach::footprint(&self.robot);
        let clearance = self.world.expect.min_clearance;
        let fixed = reach::TrueOccupancy::new(&self.world, &self.robot, &[]);
        let shortest = reach::mission_path(
            &mut reach::Search::new(&fixed, &foot, clearance),
            self.world.start,
            &self.world.mission.waypoints,
            self.world.mission.goal_tolerance,
            crate::nav::WAYPOINT_RADIUS,
        );
        let true_reach = if self.metrics.gave_up() && self.metrics.at_rest() {
            let movers: Vec<Pose2> = self.sim.mover_poses().into_iter().map(|(_, p)| p).collect();
            let now = reach::TrueOccupancy::new(&self.world, &self.robot, &movers);
            match reach::Search::new(&now, &foot, clearance).shortest(
                truth.pose,
                self.world.mission.goal(),
                self.world.mission.goal_tolerance,
            ) {
                Some(p) => metrics::TrueReach::Path(p.length),
                None => metrics::TrueReach::Unreachable,
            }
        } else {
            metrics::TrueReach::NotChecked
        };
        let last = self.last.take();
        let (plans, used, gated) = last
            .as_ref()
            .map_or((0, 0, 0), |r| (r.plans, r.bearings_used, r.bearings_gated));
        let m = self.metrics.finish(
            &truth,
            self.sim.collisions(),
            self.sim.time(),
            wall_s,
            plans,
            used,
            gated,
            shortest,
            true_reach,
        );
        let mut verdict = metrics::verdict(&self.world, &m, self.interrupted);
        if let Some(f) = &failure {
            verdict.pass = false;
            verdict
                .failures
                .insert(0, format!("the run stopped early: {f}"));
        }
        let mut recording_error = None;
        if let Some(r) = self.recorder.take()
            && let Err(e) = r.finish(&m.summary(), &verdict.to_string())
        {
            recording_error = Some(e.to_string());
        }
        if let Some((p, mut w)) = self.traj_out.take()
            && let Err(e) = w.flush()
        {
            self.traj_error.get_or_insert_with(|| {
                FileError::new(&p, format!("cannot write the trajectory: {e}"))
            });
        }
        if let Some(e) = self.traj_error.take() {
            return Err(e.into());
        }
        Ok(RunReport {
            vision: self.tally.finish(self.obstacle_cells, self.shadow_cells),
            monitor: self.safety.score,
            placement: self.placement.finish(),
            calibration: self.calibration,
            detection: self.detection,
            nav: self.nav,
            captures: self.captures,
            world: self.world.name.clone(),
            seed: self.opts.seed,
            metrics: m,
            verdict,
            trajectory: self.trajectory,
            interrupted: self.interrupted,
            recording_error,
            failure: failure.map(|f| f.to_string()),
        })
    }
}

/// Sums over a run of what the vision stage did, from the stack's reports (no truth).
struct VisionTally {
    v: VisionSummary,
    reached: (usize, usize),
}

/// FNV-1a over the bits of each value.
fn digest(h: &mut u64, values: impl IntoIterator<Item = u64>, bytes: usize) {
    for x in values {
        for b in x.to_le_bytes().into_iter().take(bytes) {
            *h = (*h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

impl VisionTally {
    fn new(robot: &RobotModel) -> VisionTally {
        VisionTally {
            v: VisionSummary {
                detector: robot.perception.detector.name().into(),
                flow: robot
                    .perception
                    .flow
                    .map_or_else(|| "off".into(), |f| f.name().into()),
                flow_digest: 0xcbf2_9ce4_8422_2325,
                droid_digest: 0xcbf2_9ce4_8422_2325,
                observables_digest: 0xcbf2_9ce4_8422_2325,
                sources: robot.perception.sources.name().into(),
                camera_hz: robot.cameras.rate_hz,
                control_hz: robot.control.rate_hz,
                ..VisionSummary::default()
            },
            reached: (0, 0),
        }
    }

    fn add(&mut self, r: &TickReport) {
        let vision = &mut self.v;
        let changed = r.integrated.iter().any(|(_, i)| i.marked + i.cleared > 0);
        if changed
            && let Some(c) = &r.obstacle_cells
            && c.len() > vision.max_obstacle_cells
        {
            vision.max_obstacle_cells = c.len();
            vision.peak_cells.clone_from(c);
        }
        vision.reflex_fired = r.reflex.1;
        vision.reflex_ticks += u64::from(r.reflex.0 != ReflexState::Idle);
        for v in &r.vision {
            self.frame(v);
        }
    }

    /// One processed frame's figures.
    fn frame(&mut self, v: &crate::stack::VisionFrame) {
        let vision = &mut self.v;
        vision.frames += 1;
        if let Some(t) = &v.ttc {
            vision.ttc_frames += 1;
            vision.ttc_ms.add(v.times.ttc_ms);
            vision.mean_ttc_regions += (t.groups.len() + t.contours.len()) as f64;
            vision.sighting_frames += u64::from(!v.sightings.is_empty());
        }
        vision.mean_corners += v.frame.left_corners.len() as f64;
        vision.mean_matches += v.frame.matches.len() as f64;
        let ms = v.times;
        vision.stereo_ms.add(ms.stereo_ms);
        if let Some(f) = &v.flow {
            vision.flow_frames += 1;
            vision.flow_ms.add(ms.flow_ms);
            if let Some(cpu) = ms.flow_cpu_ms {
                vision.flow_cpu_ms.add(cpu);
                vision.flow_cpu_frames += 1;
            }
            vision.mean_flow_corners += f.corners.len() as f64;
            vision.flow_steps_ms = vision.flow_steps_ms.add(&ms.flow_steps);
            let h = &mut vision.flow_digest;
            for c in &f.corners {
                digest(h, [c.u.to_bits() as u64, c.v.to_bits() as u64], 4);
            }
            for e in f.edgels.iter().flatten() {
                digest(h, [e.u.to_bits() as u64, e.v.to_bits() as u64], 4);
                self.reached.0 += usize::from(e.anchored());
                self.reached.1 += 1;
            }
        }
        if let Some(o) = &v.observables {
            use crate::perception::observables::PointClass;
            vision.observables_frames += 1;
            vision.observables_ms.add(ms.observables_ms);
            if o.floor_fitted {
                vision.observables_floor_frames += 1;
                vision.observables_floor_inliers += o.floor.map_or(0, |f| f.inliers) as f64;
            }
            vision.observables_obstacle_points += o.placed(PointClass::Obstacle) as f64;
            vision.observables_floor_points += o.placed(PointClass::Floor) as f64;
            vision.observables_infinity = o.infinity;
            vision.observables_scale = o.scale;
            if let Some(f) = o.floor {
                vision.observables_floor = Some([f.a, f.b, f.c]);
            }
            for p in &o.points {
                if let Some((w, s)) = p.placed {
                    digest(
                        &mut vision.observables_digest,
                        w.iter().chain([&s]).map(|x| x.to_bits()),
                        8,
                    );
                }
            }
        }
        if let Some(d) = &v.droid {
            vision.droid_frames += 1;
            vision.droid_ms.add(ms.droid_ms);
            let st = &d.stats;
            vision.droid_points += st.points as f64;
            vision.droid_visible += st.visible as f64;
            vision.droid_matched += st.matched as f64;
            vision.droid_spawned += st.spawned as f64;
            vision.droid_innovation += st.mean_innovation;
            vision.droid_facets += d.surface.facets.len() as f64;
            vision.droid_drivable += d.surface.facets.iter().filter(|f| f.drivable).count() as f64;
            vision.droid_obstacle_points += d.obstacle_points as f64;
            vision.droid_floor_points += d.floor_points as f64;
            for t in &d.tracks {
                let bits = t
                    .filter
                    .x
                    .iter()
                    .chain(t.filter.p.iter())
                    .map(|x| x.to_bits());
                digest(&mut vision.droid_digest, bits, 8);
            }
        }
    }

    fn finish(mut self, final_cells: Vec<[f64; 2]>, final_shadow: Vec<[f64; 2]>) -> VisionSummary {
        let vision = &mut self.v;
        if vision.frames > 0 {
            vision.mean_corners /= vision.frames as f64;
            vision.mean_matches /= vision.frames as f64;
            vision.stereo_ms.mean /= vision.frames as f64;
        }
        if vision.flow_frames > 0 {
            let n = vision.flow_frames as f64;
            vision.mean_flow_corners /= n;
            vision.mean_flow_edgels = self.reached.1 as f64 / n;
            vision.flow_reached = self.reached.0 as f64 / self.reached.1.max(1) as f64;
            vision.flow_ms.mean /= n;
            vision.flow_cpu_ms.mean /= vision.flow_cpu_frames.max(1) as f64;
            vision.flow_steps_ms = vision.flow_steps_ms.scale(1.0 / n);
        }
        if vision.ttc_frames > 0 {
            let n = vision.ttc_frames as f64;
            vision.mean_ttc_regions /= n;
            vision.ttc_ms.mean /= n;
        }
        if vision.observables_frames > 0 {
            let n = vision.observables_frames as f64;
            vision.observables_ms.mean /= n;
            vision.observables_obstacle_points /= n;
            vision.observables_floor_points /= n;
            vision.observables_floor_inliers /= vision.observables_floor_frames.max(1) as f64;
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
            vision.droid_ms.mean /= n;
        }
        vision.obstacle_cells = final_cells.len();
        vision.final_cells = final_cells;
        vision.final_shadow = final_shadow;
        self.v
    }
}
