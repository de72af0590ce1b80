//! `agv run [WORLD]`: one world in closed loop, its summary printed; Ctrl-C ends the run at its
//! next tick.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use agv::perception::ObstacleSources;
use agv::perception::corners::DetectorKind;
use agv::perception::flow::FlowMethod;
use agv::robot::Robot;
use agv::run::{RunOptions, RunReport, run};
use agv::sweep::Override;
use agv::sweep::overrides::{load_robot, load_world};

use super::{SeedArg, default_worlds_dir};

/// The arguments of `agv run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// The world file (default: worlds/aisle_loop.toml).
    world: Option<PathBuf>,
    #[command(flatten)]
    seed: SeedArg,
    /// Write a rerun recording here.
    #[arg(long, value_name = "FILE.rrd")]
    record: Option<PathBuf>,
    /// What the recording keeps of each frame: compact (the default: JPEG camera images, the
    /// flow's contours and arrows thinned) or full (lossless images, every edgel).
    #[arg(long, value_name = "compact|full", default_value = "compact")]
    record_detail: agv::record::Detail,
    /// Write one CSV row per control tick: t,x_true,y_true,yaw_true,x_est,y_est,yaw_est.
    #[arg(long, value_name = "FILE.csv")]
    trajectory: Option<PathBuf>,
    /// Write the obstacle layer at the end of the run: one `x,y,kind` row (metres) per occupied
    /// cell, what the stack believed stood in its way: `seen` (perceived) or `shadow` (the unseen
    /// depth behind a perceived face).
    #[arg(long, value_name = "FILE.csv")]
    obstacles: Option<PathBuf>,
    /// Stop after this many sim seconds.
    #[arg(long, value_name = "S")]
    max_time: Option<f64>,
    /// No vision: the stack sees only the factory map and cannot detect unexpected obstacles
    /// (the cameras still render into a recording). Much faster.
    #[arg(long)]
    blind: bool,
    /// `off`: the cameras render and the camera model degrades every pair, but no vision runs
    /// and the stack drives on the factory map: the simulator and its sensors alone, to time
    /// against other simulators (`worlds/bench_hall.toml`). `on` is the default.
    #[arg(long, value_name = "on|off", value_parser = parse_on_off)]
    perception: Option<bool>,
    /// Cameras without noise, blur, vibration or calibration error.
    #[arg(long)]
    ideal_cameras: bool,
    /// The corner detector of the vision stack (harris, wang-brady, susan), over the
    /// world's `[perception] detector` and the robot file's.
    #[arg(long, value_name = "NAME", value_parser = str::parse::<DetectorKind>)]
    detector: Option<DetectorKind>,
    /// The optic flow of the left camera (wave, hildreth, gong-brady, or off), over the
    /// robot file's `[perception] flow`.
    #[arg(long, value_name = "METHOD", value_parser = parse_flow)]
    flow: Option<FlowChoice>,
    /// What feeds the obstacle layer: stereo, droid (DROID alone, stereo matching off),
    /// observables (no calibration in any depth), both (stereo and DROID), all, none, or a
    /// `+`-joined list (stereo+observables); over the world's and the robot file's
    /// `[perception] obstacle_sources`.
    #[arg(long, value_name = "SOURCES", value_parser = str::parse::<ObstacleSources>)]
    obstacle_sources: Option<ObstacleSources>,
    /// Override a key of the world file or the robot file (repeatable), as a sweep's grid
    /// does: `--set camera_model.focal_error=0.05 --set perception.detector=susan`. Keys of
    /// a world's sections go to the world, the rest to the robot (`world.` or `robot.` to say).
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = Override::parse)]
    set: Vec<Override>,
}

/// `--flow`: a propagation scheme, or `off`.
#[derive(Debug, Clone, Copy)]
struct FlowChoice(Option<FlowMethod>);

fn parse_flow(s: &str) -> Result<FlowChoice, String> {
    match s {
        "off" => Ok(FlowChoice(None)),
        m => m
            .parse()
            .map(|m| FlowChoice(Some(m)))
            .map_err(|e| format!("{e}, or off")),
    }
}

impl RunArgs {
    /// Run the world with the robot of `--robot` (or the default robot): 0 when the verdict
    /// passes, 1 when it fails, 130 when interrupted, 2 when the run could not be done.
    pub fn run(self, robot: Option<&Path>) -> Result<ExitCode, String> {
        let RunArgs {
            world,
            seed: SeedArg { seed },
            record,
            record_detail,
            trajectory,
            obstacles,
            max_time,
            blind,
            perception,
            ideal_cameras,
            detector,
            flow,
            obstacle_sources,
            set,
        } = self;
        if let Some(r) = &record
            && r.extension().is_none_or(|e| e != "rrd")
        {
            // `agv sweep --record none` means no recordings; here it would be a file "none".
            return Err(format!(
                "--record {}: the recording is written to a .rrd file (rerun opens those); name one that ends in .rrd, or leave --record out for no recording",
                r.display()
            ));
        }
        let robot_path = robot.map_or_else(Robot::default_path, Path::to_path_buf);
        let robot = load_robot(&robot_path, &set).map_err(|e| e.to_string())?;
        let path = world.unwrap_or_else(|| default_worlds_dir().join("aisle_loop.toml"));
        let world = load_world(&path, &set).map_err(|e| e.to_string())?;
        let interrupt = Arc::new(AtomicBool::new(false));
        let flag = interrupt.clone();
        // A second Ctrl-C after the first is ignored here; the run ends at its next tick.
        let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
        let opts = RunOptions {
            seed,
            max_time,
            record: record.clone(),
            record_detail,
            trajectory,
            progress: true,
            interrupt: Some(interrupt),
            blind,
            perception_off: perception == Some(false),
            ideal_cameras,
            detector,
            flow: flow.map(|f| f.0),
            obstacle_sources,
        };
        println!("robot      {}", robot_path.display());
        let report = run(&world, &robot, &opts).map_err(|e| e.to_string())?;
        let off = if opts.perception_off {
            format!(
                "off (--perception off): {} stereo pairs rendered and degraded, none handed to the stack, which drives on the factory map only",
                report.captures
            )
        } else {
            "off (--blind): the factory map only".to_string()
        };
        print_report(&report, &off);
        if let Some(p) = &obstacles {
            let mut text = String::from("x,y,kind\n");
            for c in &report.vision.final_cells {
                text += &format!("{:.3},{:.3},seen\n", c[0], c[1]);
            }
            for c in &report.vision.final_shadow {
                text += &format!("{:.3},{:.3},shadow\n", c[0], c[1]);
            }
            std::fs::write(p, text)
                .map_err(|e| format!("{}: cannot write the obstacle cells: {e}", p.display()))?;
        }
        if let Some(r) = &record
            && report.recording_error.is_none()
        {
            let size = std::fs::metadata(r).map_or(String::new(), |m| {
                format!(", {:.1} MB", m.len() as f64 / 1e6)
            });
            println!(
                "recording  {}{size} (open with: rerun {})",
                r.display(),
                r.display()
            );
        }
        Ok(exit_code(&report))
    }
}

/// The exit code of a finished run: 2 (with the failure on stderr) if the run failed, 130 if
/// it was interrupted, 0 if the verdict passed, 1 if not.
fn exit_code(report: &RunReport) -> ExitCode {
    if let Some(f) = &report.failure {
        eprintln!("error: {f}");
        return ExitCode::from(2);
    }
    if report.interrupted {
        ExitCode::from(130)
    } else if report.verdict.pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// What the stack said of its mission, for the summary (its word, not the verdict's).
fn said(m: &agv::run::Metrics) -> String {
    let at = m
        .declared_at
        .map_or(String::new(), |t| format!(" at {t:.1} s"));
    match &m.status {
        agv::nav::NavStatus::Unreachable(why) => {
            format!("the stack declared the goal unreachable{at} ({why})")
        }
        s => format!("the stack said {}{at}", s.name()),
    }
}

/// The summary of a finished run on stdout, one line per aspect (a recording that could not be
/// written as a warning on stderr).
/// The run's summary; `vision_off` says why there was no vision, if there was none.
fn print_report(r: &RunReport, vision_off: &str) {
    let m = &r.metrics;
    println!("world      {} (seed {})", r.world, r.seed);
    println!("outcome    {} (truth); {}", m.outcome, said(m));
    match m.true_reach {
        agv::run::TrueReach::Path(len) => println!(
            "true reach a {len:.1} m collision-free path led from where it stopped to the goal"
        ),
        agv::run::TrueReach::Unreachable => {
            println!("true reach no collision-free path from where it stopped to the goal")
        }
        agv::run::TrueReach::NotChecked => {}
    }
    println!(
        "path       {:.1} m travelled, {}, {} plan(s)",
        m.path_length,
        match (m.shortest_path, m.path_efficiency()) {
            (Some(s), Some(e)) => format!("shortest {s:.1} m (efficiency {e:.2})"),
            (Some(s), None) => format!("shortest {s:.1} m"),
            (None, _) => "no collision-free path through the mission on the true map".into(),
        },
        m.plans
    );
    println!(
        "safety     {} collision(s), minimum clearance {:.3} m",
        m.collisions.len(),
        m.min_clearance
    );
    if let (Some(p50), Some(p90), Some(far)) =
        (r.placement.p50, r.placement.p90, r.placement.far_share)
    {
        println!(
            "placement  {} obstacle points sent to the map; truth: from each along the ray from the true camera to the first true surface median {:.3} m, 90th percentile {:.3} m; {:.1} % farther than {} m from any surface",
            r.placement.points,
            p50,
            p90,
            100.0 * far,
            agv::run::placement::FAR
        );
    }
    let cal = &r.calibration;
    if let Some(last) = &cal.last {
        let show = |a: [f64; 3]| format!("{:+.3}/{:+.3}/{:+.3}", a[0], a[1], a[2]);
        let settled = match &cal.settled {
            Some(e) => format!(
                "at {:.0} s {} deg (residual {}), ",
                agv::run::selfcal::SETTLE_S,
                show(e.roll_pitch_yaw_deg()),
                show(cal.residual_deg(e))
            ),
            None => String::new(),
        };
        println!(
            "selfcal    right camera roll/pitch/yaw, truth {} deg; estimate {}at the end {} deg (residual {}, 1 sigma {}) from {} frames",
            show(cal.truth_deg),
            settled,
            show(last.roll_pitch_yaw_deg()),
            show(cal.residual_deg(last)),
            show(last.sigma_deg()),
            last.frames
        );
    }
    let ms = &r.monitor;
    if ms.acted_ticks > 0 || ms.in_zone_ticks > 0 || !ms.times_to_stop.is_empty() {
        let hz = r.vision.control_hz.max(1.0);
        println!(
            "monitor    acted {:.1} s (stop {:.1} s); truth: {} entr{} of the stop zone, stopped within {}, stop held {:.0} % of {:.1} s, false stops {:.1} % of the run",
            ms.acted_ticks as f64 / hz,
            ms.stop_ticks as f64 / hz,
            ms.times_to_stop.len(),
            if ms.times_to_stop.len() == 1 {
                "y"
            } else {
                "ies"
            },
            match ms.worst_time_to_stop() {
                Some(t) => format!("{t:.2} s"),
                None => "never on one".into(),
            },
            100.0 * ms.held_share(),
            ms.in_zone_ticks as f64 / hz,
            100.0 * ms.false_stop_share()
        );
    }
    let d = &r.detection;
    if d.frames > 0 {
        println!(
            "movers     truth: on view {} mover-frames, an object on the mover in {:.0} % ({} of the {} with the mover moving, {} of the {} of those along the line of sight), {:.2} objects on nothing a frame (of {} frames), tracked velocity error {} over {} track-frames",
            d.in_view,
            100.0 * d.recall(),
            d.moving[1],
            d.moving[0],
            d.along_sight[1],
            d.along_sight[0],
            d.false_per_frame(),
            d.frames,
            d.median_speed_error()
                .map_or_else(|| "-".into(), |e| format!("{e:.2} m/s median")),
            d.speed_errors.len()
        );
    }
    if r.nav.yield_ticks > 0 {
        println!(
            "yielding   to moving objects for {:.1} s; pulled aside {} time(s) for something coming head-on",
            r.nav.yield_ticks as f64 / r.vision.control_hz.max(1.0),
            r.nav.pull_asides
        );
    }
    for (t, e) in &r.nav.events {
        println!("event      {t:.1} s: {e}");
    }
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
        let stereo = if v.sources == "droid" || v.sources == "none" {
            "corners (stereo matching off)"
        } else {
            "stereo"
        };
        println!(
            "stages     {stereo} {:.1} ms a pair (at most {:.1}), flow {:.1} ms a frame (at most {:.1}), droid {:.1} (at most {:.1}): {:.0} %, {:.0} % and {:.0} % of the {:.1} ms a frame has at 3x real time",
            v.stereo_ms.mean,
            v.stereo_ms.max,
            v.flow_ms.mean,
            v.flow_ms.max,
            v.droid_ms.mean,
            v.droid_ms.max,
            100.0 * v.stereo_ms.mean / budget,
            100.0 * v.flow_ms.mean / budget,
            100.0 * v.droid_ms.mean / budget,
            budget
        );
        if v.flow_frames > 0 {
            let s = v.flow_steps_ms;
            println!(
                "flow steps edges {:.1} ms, normal flow {:.1}, corners {:.1}, tracking {:.1}, propagation {:.1}",
                s.edges_ms, s.normal_ms, s.corners_ms, s.tracking_ms, s.propagation_ms
            );
            if v.flow_cpu_frames > 0 {
                println!(
                    "flow cpu   {:.1} ms a frame of processor time on the flow's thread (at most {:.1}), of its {:.1} ms wall: the rest it waited for a core",
                    v.flow_cpu_ms.mean, v.flow_cpu_ms.max, v.flow_ms.mean
                );
            }
        }
        if v.observables_frames > 0 {
            println!(
                "observables {} frames: a floor fitted on {} ({:.0} inliers), {:.1} obstacle and {:.1} floor points placed a frame, from the corners' tau * v the scale f B {} px m and the disparity at infinity {:.1} px, the floor at the end d = {}, {:.1} ms a frame (at most {:.1})",
                v.observables_frames,
                v.observables_floor_frames,
                v.observables_floor_inliers,
                v.observables_obstacle_points,
                v.observables_floor_points,
                v.observables_scale
                    .map_or_else(|| "unknown".into(), |k| format!("{k:.1}")),
                v.observables_infinity,
                v.observables_floor.map_or_else(
                    || "none".to_string(),
                    |[a, b, c]| format!("{a:.4} u + {b:.4} v + {c:.2}")
                ),
                v.observables_ms.mean,
                v.observables_ms.max
            );
        }
        if v.ttc_frames > 0 {
            println!(
                "ttc        {} frames: {:.1} coplanar groups and closed contours a frame, {:.1} ms a frame (at most {:.1}) on top of the flow; a surface approaching ahead on {} frames; reflex fired {} time(s), braking or holding for {:.1} s",
                v.ttc_frames,
                v.mean_ttc_regions,
                v.ttc_ms.mean,
                v.ttc_ms.max,
                v.sighting_frames,
                v.reflex_fired,
                v.reflex_ticks as f64 / v.control_hz
            );
        }
    } else {
        println!("vision     {vision_off}");
    }
    println!(
        "speed      {:.1} s simulated in {:.2} s wall: real-time factor {:.1}",
        m.sim_time, m.wall_time, m.real_time_factor
    );
    match peak_resident_bytes() {
        Some(b) => println!(
            "memory     peak resident {:.0} MiB (the whole process, VmHWM)",
            b as f64 / (1024.0 * 1024.0)
        ),
        None => println!("memory     peak resident unknown (no /proc/self/status)"),
    }
    println!("verdict    {}", r.verdict);
    if let Some(e) = &r.recording_error {
        eprintln!("warning: {e}");
    }
}

/// `on` or `off`.
fn parse_on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(format!("`{s}`: say on or off")),
    }
}

/// The process's peak resident memory so far (Linux's `VmHWM`), bytes.
pub fn peak_resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line
        .trim_start_matches("VmHWM:")
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kib * 1024)
}
