//! The closed loop on its own thread for the viewer: the UI sends commands (play, pause, step,
//! speed, drop a box, set a goal) and reads the latest [`Snapshot`], so the window stays live
//! while a tick's vision takes its time. The loop is [`crate::run::live::Live`], the one `agv run`
//! drives: without commands that change the world, the run is the same run.

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::math::Pose2;
use crate::nav::costmap::Costmap;
use crate::observation::StereoImages;
use crate::robot::Robot;
use crate::run::RunOptions;
use crate::run::live::Live;
use crate::stack::{StageTimes, VisionFrame};
use crate::world::{Solid, World};

/// What the UI asks of the loop.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Run at the set speed.
    Play,
    /// Stop at the end of the tick under way.
    Pause,
    /// One control tick (pauses first).
    Step,
    /// Sim seconds per wall second; None: as fast as it goes.
    Speed(Option<f64>),
    /// Drop a box of the given size (x, y, z, metres) standing at this floor point.
    DropBox([f64; 2], [f64; 3]),
    /// A new goal at this floor point.
    SetGoal([f64; 2]),
}

/// The costmap as an image for the map (one pixel a cell, row 0 at the grid's highest y).
#[derive(Debug, Clone)]
pub struct CostImage {
    /// The costmap's revision it was drawn at.
    pub revision: u64,
    /// Cells along x and y.
    pub size: [usize; 2],
    /// World position of the centre of cell (0, 0), metres.
    pub origin: [f64; 2],
    /// Cell side, metres.
    pub resolution: f64,
    /// RGBA, row-major from the highest y (as on the screen): the factory's static layer dark grey, perceived
    /// obstacles red, the inflated cost as a violet haze, free cells transparent.
    pub rgba: Vec<u8>,
}

impl CostImage {
    fn of(map: &Costmap) -> CostImage {
        let s = &map.spec;
        let mut rgba = vec![0u8; s.width * s.height * 4];
        for (k, px) in rgba.chunks_exact_mut(4).enumerate() {
            // Image rows run down the screen, from the grid's highest y.
            let (row, i) = (k / s.width, k % s.width);
            let idx = s.index(i, s.height - 1 - row);
            let c: [u8; 4] = if map.static_layer[idx] {
                [70, 70, 78, 255]
            } else if map.obstacles.occupied(idx) {
                [230, 40, 40, 255]
            } else if map.obstacles.shadowed(idx) {
                // Behind a perceived obstacle's face, taken as occupied until its floor is seen.
                [230, 140, 60, 200]
            } else if map.cost[idx] == crate::nav::costmap::LETHAL {
                [160, 90, 200, 130]
            } else {
                // The inflated cost (a few thousand at most near the lethal band).
                let a = (map.cost[idx] as f64 / 40.0).clamp(0.0, 90.0) as u8;
                [160, 90, 200, a]
            };
            px.copy_from_slice(&c);
        }
        CostImage {
            revision: map.revision(),
            size: [s.width, s.height],
            origin: s.origin,
            resolution: s.resolution,
            rgba,
        }
    }
}

/// A processed stereo frame as the cameras panel shows it: the pair's images and what each
/// stage found on them, in pixels (x right, y down, pixel centres at integers).
#[derive(Debug, Clone, Default)]
pub struct FrameView {
    /// The physics step the pair was taken at.
    pub step: u64,
    /// The pair, as the stack got it (None when it was no longer kept).
    pub images: Option<Arc<StereoImages>>,
    /// Corners of the left and right images.
    pub left_corners: Vec<[f32; 2]>,
    /// Corners of the right image.
    pub right_corners: Vec<[f32; 2]>,
    /// Stereo matches: left point, disparity (px), depth (m, NaN unknown).
    pub matches: Vec<([f32; 2], f32, f64)>,
    /// Flow arrows on the left image (every 4th edgel with a flow): origin, flow (px).
    pub flow: Vec<([f32; 2], [f32; 2])>,
    /// DROID's visible points on the left image, and whether each came from stereo.
    pub droid: Vec<([f64; 2], bool)>,
    /// DROID's surface on the left image: each facet's corners, and whether it is drivable
    /// (else floor-like but not reached, else off the floor: 2, 1, 0).
    pub droid_facets: Vec<([[f32; 2]; 3], u8)>,
    /// Time-to-contact groups: box (x0, y0, x1, y1) and τ in seconds (None: receding).
    pub ttc: Vec<([f32; 4], Option<f64>)>,
    /// Wall time of each stage on this frame.
    pub times: StageTimes,
}

impl FrameView {
    fn of(v: &VisionFrame, images: Option<Arc<StereoImages>>) -> FrameView {
        let f = &v.frame;
        let pts =
            |cs: &[crate::perception::corners::Corner]| cs.iter().map(|c| [c.x, c.y]).collect();
        let depth = |i: usize| {
            if f.points.len() == f.matches.len() {
                f.points[i].p.z
            } else {
                f64::NAN
            }
        };
        let mut flow = Vec::new();
        if let Some(fl) = &v.flow {
            for (c, e) in fl.contours.iter().zip(&fl.edgels) {
                for (g, m) in c.edgels.iter().zip(e).step_by(4) {
                    if let Some((u, w)) = m.flow() {
                        flow.push(([g.x, g.y], [u, w]));
                    }
                }
            }
        }
        let droid = v.droid.as_ref().map_or_else(Vec::new, |d| {
            d.tracks
                .iter()
                .filter(|t| t.visible && t.seen >= 2)
                .map(|t| (t.px, t.from_stereo))
                .collect()
        });
        let droid_facets = v.droid.as_ref().map_or_else(Vec::new, |d| {
            let s = &d.surface;
            s.facets
                .iter()
                .map(|f| {
                    let q = f.v.map(|i| {
                        let px = s.vertices[i].px;
                        [px[0] as f32, px[1] as f32]
                    });
                    (q, if f.drivable { 2 } else { u8::from(f.floor) })
                })
                .collect()
        });
        let ttc = v.ttc.as_ref().map_or_else(Vec::new, |t| {
            t.groups
                .iter()
                .map(|g| (g.bbox(), g.tau_frames().map(|n| n * v.frame_dt)))
                .collect()
        });
        FrameView {
            step: v.step,
            images,
            left_corners: pts(&f.left_corners),
            right_corners: pts(&f.right_corners),
            matches: f
                .matches
                .iter()
                .enumerate()
                .map(|(i, m)| (m.left, m.disparity, depth(i)))
                .collect(),
            flow,
            droid,
            droid_facets,
            ttc,
            times: v.times,
        }
    }
}

/// A moving object the stack follows: where it is, its velocity, its size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovingObject {
    /// World position, metres.
    pub position: [f64; 2],
    /// World velocity, m/s.
    pub velocity: [f64; 2],
    /// Its extent, metres.
    pub radius: f64,
}

/// Everything the UI draws of one moment of the run.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Control ticks run.
    pub tick: u64,
    /// Sim time, seconds.
    pub time: f64,
    /// Sim seconds over wall seconds since the run began.
    pub real_time_factor: f64,
    /// The truth says the run has settled (reached and held, or at rest).
    pub settled: bool,
    /// The stack's status, in words.
    pub status: String,
    /// The stack believes it is localised.
    pub localised: bool,
    /// The robot's true pose (display only).
    pub truth: Pose2,
    /// The stack's estimate.
    pub estimate: Pose2,
    /// The estimate's position covariance, m².
    pub covariance: [[f64; 2]; 2],
    /// The current plan, world metres.
    pub plan: Vec<[f64; 2]>,
    /// The mission's waypoints (the last is the goal).
    pub waypoints: Vec<[f64; 2]>,
    /// The costmap, redrawn when it changes.
    pub costmap: Option<Arc<CostImage>>,
    /// The obstacle layer's occupied cells (world x, y), as last reported.
    pub obstacle_cells: Vec<[f64; 2]>,
    /// The movers where they truly are.
    pub movers: Vec<(Solid, Pose2)>,
    /// What the map does not know, as it truly is (dropped boxes included).
    pub unexpected: Vec<Solid>,
    /// The newest processed frame.
    pub frame: Option<Arc<FrameView>>,
    /// The moving objects the stack follows.
    pub objects: Vec<MovingObject>,
    /// Collision episodes so far.
    pub collisions: usize,
    /// True clearance to the nearest thing, metres.
    pub clearance: f64,
    /// The last events the stack and the loop reported (time, text), newest last.
    pub events: Vec<(f64, String)>,
    /// Why the loop stopped, if it failed.
    pub failure: Option<String>,
}

/// One row of the plots, a control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotRow {
    /// Sim time, seconds.
    pub time: f64,
    /// The robot's true pose.
    pub truth: Pose2,
    /// The stack's estimate.
    pub estimate: Pose2,
    /// Distance from the estimate to the truth, metres.
    pub localisation_error: f64,
    /// True clearance, metres.
    pub clearance: f64,
    /// Sim seconds over wall seconds since the run began.
    pub real_time_factor: f64,
    /// The newest frame's stage times (stereo, flow, DROID, τ), ms; NaN before one.
    pub stage_ms: [f64; 4],
}

/// What the loop thread shares with the UI.
#[derive(Debug, Default)]
struct Shared {
    snapshot: Option<Arc<Snapshot>>,
    rows: Vec<PlotRow>,
    playing: bool,
    refusal: Option<String>,
    /// The loop could not start, or stopped on a bug.
    setup_error: Option<String>,
}

/// The loop thread and its mailboxes.
pub struct Session {
    tx: Sender<Command>,
    shared: Arc<Mutex<Shared>>,
    thread: Option<JoinHandle<()>>,
}

/// How many recent pairs are kept to show with their frames when those come back.
const PAIRS_KEPT: usize = 16;
/// How many events the snapshot keeps.
const EVENTS_KEPT: usize = 12;

impl Session {
    /// Start the loop thread on a world, paused at tick 0; `wake` is called after each new
    /// snapshot (the UI's repaint request).
    pub fn start(
        world: World,
        robot: Robot,
        opts: RunOptions,
        wake: Box<dyn Fn() + Send>,
    ) -> Session {
        let (tx, rx) = channel();
        let shared = Arc::new(Mutex::new(Shared::default()));
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("agv-view-loop".into())
            .spawn(move || {
                let shared = s.clone();
                let run =
                    std::panic::catch_unwind(std::panic::AssertUnwindSafe(
                        move || match Live::new(&world, &robot, &opts) {
                            Ok(live) => Driver::new(live, s, wake).run(rx),
                            Err(e) => {
                                lock(&s).setup_error = Some(format!("could not start: {e}"));
                                wake();
                            }
                        },
                    ));
                // A panic in the loop (a bug) is said in the window, not lost with the thread.
                if let Err(p) = run {
                    let why = p
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_else(|| "no message".into());
                    let mut sh = lock(&shared);
                    sh.setup_error = Some(format!("the loop stopped on a bug: {why}"));
                    sh.playing = false;
                }
            })
            .ok();
        if thread.is_none() {
            lock(&shared).setup_error = Some("cannot start the loop's thread".into());
        }
        Session { tx, shared, thread }
    }

    /// Send a command (ignored once the loop has ended).
    pub fn send(&self, c: Command) {
        let _ = self.tx.send(c);
    }

    /// The newest snapshot.
    pub fn snapshot(&self) -> Option<Arc<Snapshot>> {
        lock(&self.shared).snapshot.clone()
    }

    /// The plot rows since the last call.
    pub fn take_rows(&self) -> Vec<PlotRow> {
        std::mem::take(&mut lock(&self.shared).rows)
    }

    /// Is the loop playing?
    pub fn playing(&self) -> bool {
        lock(&self.shared).playing
    }

    /// The last refused command's reason, once.
    pub fn take_refusal(&self) -> Option<String> {
        lock(&self.shared).refusal.take()
    }

    /// Why the loop could not start, or stopped on a bug.
    pub fn setup_error(&self) -> Option<String> {
        lock(&self.shared).setup_error.clone()
    }

    /// Wait until the loop has run `tick` ticks (or failed, or `timeout` passed); for tests
    /// and scripts. True when it got there.
    pub fn wait_for_tick(&self, tick: u64, timeout: Duration) -> bool {
        let t0 = Instant::now();
        loop {
            {
                let s = lock(&self.shared);
                if s.snapshot.as_ref().is_some_and(|x| x.tick >= tick) {
                    return true;
                }
                if s.setup_error.is_some()
                    || s.snapshot.as_ref().is_some_and(|x| x.failure.is_some())
                {
                    return false;
                }
            }
            if t0.elapsed() > timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        // Closing the channel ends the thread at its next command check.
        let (tx, _) = channel();
        drop(std::mem::replace(&mut self.tx, tx));
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A panic on the loop thread poisons nothing the UI needs to distrust: take the data.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The loop thread's state.
struct Driver {
    live: Live,
    shared: Arc<Mutex<Shared>>,
    wake: Box<dyn Fn() + Send>,
    pairs: VecDeque<(u64, Arc<StereoImages>)>,
    plan: Vec<[f64; 2]>,
    frame: Option<Arc<FrameView>>,
    objects: Vec<MovingObject>,
    costmap: Option<Arc<CostImage>>,
    events: VecDeque<(f64, String)>,
    failure: Option<String>,
    /// Sim seconds per wall second (None: flat out), and the moment and sim time it was set.
    speed: Option<f64>,
    anchor: (Instant, f64),
    playing: bool,
    /// The tick of the last plot row.
    row_tick: u64,
}

impl Driver {
    fn new(live: Live, shared: Arc<Mutex<Shared>>, wake: Box<dyn Fn() + Send>) -> Driver {
        let mut d = Driver {
            live,
            shared,
            wake,
            pairs: VecDeque::new(),
            plan: Vec::new(),
            frame: None,
            objects: Vec::new(),
            costmap: None,
            events: VecDeque::new(),
            failure: None,
            speed: Some(1.0),
            anchor: (Instant::now(), 0.0),
            playing: false,
            row_tick: 0,
        };
        d.publish();
        d
    }

    fn run(mut self, rx: Receiver<Command>) {
        loop {
            let wait = if !self.playing || self.failure.is_some() {
                None
            } else {
                match self.speed {
                    None => Some(Duration::ZERO),
                    Some(s) => {
                        // Sim time ahead of the wall's pace: wait for the wall, still listening.
                        let due = self.anchor.1 + s * self.anchor.0.elapsed().as_secs_f64();
                        let ahead = self.live.time() - due;
                        Some(Duration::from_secs_f64((ahead / s).max(0.0)))
                    }
                }
            };
            let cmd = match wait {
                None => match rx.recv() {
                    Ok(c) => Some(c),
                    Err(_) => return,
                },
                Some(d) if d.is_zero() => match rx.try_recv() {
                    Ok(c) => Some(c),
                    Err(std::sync::mpsc::TryRecvError::Empty) => None,
                    Err(std::sync::mpsc::TryRecvError::Disconnected) => return,
                },
                Some(d) => match rx.recv_timeout(d.min(Duration::from_millis(50))) {
                    Ok(c) => Some(c),
                    Err(RecvTimeoutError::Timeout) => continue,
                    Err(RecvTimeoutError::Disconnected) => return,
                },
            };
            match cmd {
                Some(c) => self.command(c),
                None => {
                    self.tick();
                    if self.live.settled() {
                        // Stop at the verdict; a new goal or Play goes on.
                        self.set_playing(false);
                    }
                    self.publish();
                }
            }
        }
    }

    fn set_playing(&mut self, on: bool) {
        self.playing = on;
        self.anchor = (Instant::now(), self.live.time());
        lock(&self.shared).playing = on;
    }

    fn command(&mut self, c: Command) {
        match c {
            Command::Play => self.set_playing(true),
            Command::Pause => self.set_playing(false),
            Command::Step => {
                self.set_playing(false);
                if self.failure.is_none() {
                    self.tick();
                }
                self.publish();
            }
            Command::Speed(s) => {
                self.speed = s.filter(|v| v.is_finite() && *v > 0.0);
                self.anchor = (Instant::now(), self.live.time());
            }
            Command::DropBox(at, size) => {
                let r = self.live.drop_box(at, size, 0.0);
                self.note(r.map(|()| format!("dropped a box at ({:.2}, {:.2})", at[0], at[1])));
            }
            Command::SetGoal(at) => {
                let r = self.live.set_goal(at);
                self.note(r.map(|()| format!("new goal at ({:.2}, {:.2})", at[0], at[1])));
            }
        }
    }

    fn note(&mut self, r: Result<String, crate::run::live::Refused>) {
        match r {
            Ok(text) => self.event(self.live.time(), text),
            Err(e) => lock(&self.shared).refusal = Some(e.0),
        }
        self.publish();
    }

    fn event(&mut self, t: f64, text: String) {
        self.events.push_back((t, text));
        while self.events.len() > EVENTS_KEPT {
            self.events.pop_front();
        }
    }

    fn tick(&mut self) {
        if let Err(e) = self.live.tick() {
            self.failure = Some(e.to_string());
            self.set_playing(false);
            return;
        }
        if let Some(p) = self.live.take_pair() {
            self.pairs.push_back((p.step, Arc::new(p)));
            while self.pairs.len() > PAIRS_KEPT {
                self.pairs.pop_front();
            }
        }
        let t = self.live.time();
        let Some(r) = self.live.last() else {
            return;
        };
        if let Some(p) = &r.new_plan {
            self.plan.clone_from(p);
        }
        if let Some(v) = r.vision.last() {
            let images = self
                .pairs
                .iter()
                .find(|(s, _)| *s == v.step)
                .map(|(_, i)| i.clone());
            self.frame = Some(Arc::new(FrameView::of(v, images)));
            self.objects = v
                .objects
                .iter()
                .map(|o| MovingObject {
                    position: [o.x[0], o.x[1]],
                    velocity: [o.x[2], o.x[3]],
                    radius: o.radius,
                })
                .collect();
        }
        let events = r.events.clone();
        for e in events {
            self.event(t, e);
        }
    }

    fn publish(&mut self) {
        let time = self.live.time();
        let truth = self.live.truth().pose;
        let (status, localised, estimate) = match self.live.last() {
            Some(r) => (
                match &r.status {
                    crate::nav::NavStatus::Unreachable(why) => format!("unreachable: {why}"),
                    s => s.name().to_string(),
                },
                r.localised,
                r.estimate,
            ),
            None => ("starting".to_string(), false, truth),
        };
        let covariance = match self.live.stack() {
            Some(s) => {
                let rev = s.costmap().revision();
                if self.costmap.as_ref().is_none_or(|c| c.revision != rev) {
                    self.costmap = Some(Arc::new(CostImage::of(s.costmap())));
                }
                s.position_covariance()
            }
            None => [[0.0; 2]; 2],
        };
        let wall = self.live.wall_s();
        let row = PlotRow {
            time,
            truth,
            estimate,
            localisation_error: truth.distance_to([estimate.x, estimate.y]),
            clearance: self.live.clearance(),
            real_time_factor: if wall > 0.0 { time / wall } else { 0.0 },
            stage_ms: self.frame.as_ref().map_or([f64::NAN; 4], |f| {
                [
                    f.times.stereo_ms,
                    f.times.flow_ms,
                    f.times.droid_ms,
                    f.times.ttc_ms,
                ]
            }),
        };
        let w = self.live.world();
        let snap = Snapshot {
            tick: self.live.ticks(),
            time,
            real_time_factor: row.real_time_factor,
            settled: self.live.settled(),
            status,
            localised,
            truth,
            estimate,
            covariance,
            plan: self.plan.clone(),
            waypoints: w.mission.waypoints.clone(),
            costmap: self.costmap.clone(),
            obstacle_cells: self.live.obstacle_cells().to_vec(),
            movers: self.live.movers(),
            unexpected: w.unexpected.clone(),
            frame: self.frame.clone(),
            objects: self.objects.clone(),
            collisions: self.live.collisions(),
            clearance: row.clearance,
            events: self.events.iter().cloned().collect(),
            failure: self.failure.clone(),
        };
        {
            let mut s = lock(&self.shared);
            s.snapshot = Some(Arc::new(snap));
            if self.live.ticks() > self.row_tick {
                s.rows.push(row);
                self.row_tick = self.live.ticks();
            }
        }
        (self.wake)();
    }
}
