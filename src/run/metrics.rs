//! Scoring a run against truth, and the verdict against the world's expectations.
//!
//! The verdict is judged on truth alone. What the stack says of itself (its status, its pose
//! estimate, whether it thinks it is localised) is kept in the metrics for the messages, and the
//! one thing taken from it is the *claim* that the goal is unreachable, which truth must then
//! confirm: the robot truly at rest, and a search on the true occupancy finding no way.

use std::fmt;

use crate::math::{Pose2, wrap_angle};
use crate::nav::NavStatus;
use crate::sim::{Collision, Truth};
use crate::world::{ExpectedOutcome, World};

/// Below this planar speed (m/s) ...
pub const STOPPED_SPEED: f64 = 0.05;
/// ... and this yaw rate (rad/s) the robot is truly stopped.
pub const STOPPED_YAW_RATE: f64 = 0.05;
/// Reached: at the goal and stopped, and still within the tolerance this long after (s).
pub const REACHED_HOLD: f64 = 3.0;
/// At rest: stopped and still stopped this long after (s).
pub const REST_HOLD: f64 = 5.0;

/// What truly happened, from the true chassis pose and velocity alone.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The true chassis centre came within the goal tolerance with the robot stopped at `at`
    /// (sim s), and was still within it `REACHED_HOLD` seconds later.
    Reached {
        /// Sim time at which the robot stopped within the tolerance, seconds.
        at: f64,
    },
    /// Stopped away from the goal since `since` (sim s) and still stopped `REST_HOLD` seconds
    /// later, at the end of the run.
    AtRest {
        /// Sim time since which the robot has stood still, seconds.
        since: f64,
        /// Distance from the chassis centre to the goal, metres.
        goal_distance: f64,
    },
    /// Neither by the end of the run.
    Unsettled {
        /// Distance from the chassis centre to the goal at the end, metres.
        goal_distance: f64,
        /// Speed at the end of the run, m/s.
        speed: f64,
    },
}

impl Outcome {
    /// The outcome's short name in reports ("reached", "at_rest", ...).
    pub fn name(&self) -> &'static str {
        match self {
            Outcome::Reached { .. } => "reached",
            Outcome::AtRest { .. } => "at rest",
            Outcome::Unsettled { .. } => "unsettled",
        }
    }
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Outcome::Reached { at } => write!(f, "reached at {at:.1} s"),
            Outcome::AtRest {
                since,
                goal_distance,
            } => write!(
                f,
                "at rest since {since:.1} s, {goal_distance:.2} m from the goal"
            ),
            Outcome::Unsettled {
                goal_distance,
                speed,
            } => write!(
                f,
                "not settled at the end ({speed:.2} m/s, {goal_distance:.2} m from the goal)"
            ),
        }
    }
}

/// Whether the goal could truly be reached (from the true occupancy, for the real footprint).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrueReach {
    /// Not searched (the stack did not give up).
    NotChecked,
    /// No collision-free path from where the robot stopped.
    Unreachable,
    /// A path of this length (m) exists from where it stopped.
    Path(f64),
}

/// What a run achieved, measured against truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// What truly happened.
    pub outcome: Outcome,
    /// The stack's own status at the end, and when it first declared a final one (its word).
    pub status: NavStatus,
    /// Sim time (s) at which the stack first declared a final status; None if it never did.
    pub declared_at: Option<f64>,
    /// The truth search from where the robot stopped, when the stack gave up.
    pub true_reach: TrueReach,
    /// Sim seconds the run lasted.
    pub sim_time: f64,
    /// Wall-clock seconds the run took.
    pub wall_time: f64,
    /// Sim seconds per wall second.
    pub real_time_factor: f64,
    /// Distance the robot truly travelled, metres.
    pub path_length: f64,
    /// The shortest collision-free path through the mission on the true static occupancy, for
    /// the real footprint at the world's `min_clearance` (None: none exists).
    pub shortest_path: Option<f64>,
    /// Every contact of the chassis with the world.
    pub collisions: Vec<Collision>,
    /// Smallest chassis clearance over the run, metres.
    pub min_clearance: f64,
    /// Localisation error statistics over the ticks after the world's `localise_within_s`.
    pub position_rms: f64,
    /// Largest position error, metres.
    pub position_max: f64,
    /// RMS heading error, radians.
    pub heading_rms: f64,
    /// Largest heading error, radians.
    pub heading_max: f64,
    /// When the stack first declared itself localised (its word; not used by the verdict).
    pub localised_at: Option<f64>,
    /// Speed at the end of the run, m/s.
    pub final_speed: f64,
    /// True distance from the chassis centre to the goal at the end, metres.
    pub final_goal_distance: f64,
    /// Paths the planner made over the run.
    pub plans: u32,
    /// Scanner bearings the localiser accepted.
    pub bearings_accepted: u64,
    /// Scanner bearings the localiser rejected (gated out as outliers or unidentified).
    pub bearings_rejected: u64,
}

impl Metrics {
    /// Distance travelled over the shortest collision-free path (1 is perfect; None when the
    /// robot did not reach the goal or no path exists).
    pub fn path_efficiency(&self) -> Option<f64> {
        match (&self.outcome, self.shortest_path) {
            (Outcome::Reached { .. }, Some(s)) if s > 0.0 => Some(self.path_length / s),
            _ => None,
        }
    }

    /// Named scalars for the recording's summary. Nothing measured on the wall clock goes in:
    /// a recording must be the same for the same seed.
    pub fn summary(&self) -> Vec<(String, f64)> {
        let mut v = vec![
            ("sim_time_s".into(), self.sim_time),
            ("path_length_m".into(), self.path_length),
            ("collisions".into(), self.collisions.len() as f64),
            ("min_clearance_m".into(), self.min_clearance),
            ("position_rms_m".into(), self.position_rms),
            ("position_max_m".into(), self.position_max),
            ("heading_rms_deg".into(), self.heading_rms.to_degrees()),
            ("heading_max_deg".into(), self.heading_max.to_degrees()),
        ];
        if let Outcome::Reached { at } = self.outcome {
            v.push(("reached_at_s".into(), at));
        }
        if let Some(e) = self.path_efficiency() {
            v.push(("path_efficiency".into(), e));
        }
        v
    }
}

/// Follows a run tick by tick on truth.
pub(super) struct Tracker {
    goal: [f64; 2],
    tolerance: f64,
    localise_after: f64,
    last: Option<[f64; 2]>,
    path_length: f64,
    min_clearance: f64,
    sq_pos: f64,
    sq_yaw: f64,
    n: u64,
    max_pos: f64,
    max_yaw: f64,
    localised_at: Option<f64>,
    declared_at: Option<f64>,
    status: NavStatus,
    /// Since when truly stopped (None while moving).
    stopped_since: Option<f64>,
    /// Since when truly at the goal, having arrived stopped (None while away).
    arrived_at: Option<f64>,
    reached_at: Option<f64>,
    time: f64,
}

impl Tracker {
    pub(super) fn new(world: &World) -> Self {
        Self {
            goal: world.mission.goal(),
            tolerance: world.mission.goal_tolerance,
            localise_after: world.expect.localise_within_s,
            last: None,
            path_length: 0.0,
            min_clearance: f64::INFINITY,
            sq_pos: 0.0,
            sq_yaw: 0.0,
            n: 0,
            max_pos: 0.0,
            max_yaw: 0.0,
            localised_at: None,
            declared_at: None,
            status: NavStatus::Localising,
            stopped_since: None,
            arrived_at: None,
            reached_at: None,
            time: 0.0,
        }
    }

    /// A new goal while running: the holds at the goal start again.
    pub(super) fn set_goal(&mut self, goal: [f64; 2]) {
        self.goal = goal;
        self.arrived_at = None;
        self.reached_at = None;
        self.declared_at = None;
        self.stopped_since = None;
    }

    /// One control tick: the truth, and the stack's word (its estimate, whether it thinks it is
    /// localised, its status).
    pub(super) fn tick(
        &mut self,
        truth: &Truth,
        est: &Pose2,
        localised: bool,
        clearance: f64,
        status: &NavStatus,
    ) {
        let t = truth.time;
        self.time = t;
        let p = [truth.pose.x, truth.pose.y];
        if let Some(l) = self.last {
            self.path_length += (p[0] - l[0]).hypot(p[1] - l[1]);
        }
        self.last = Some(p);
        self.min_clearance = self.min_clearance.min(clearance);
        if localised && self.localised_at.is_none() {
            self.localised_at = Some(t);
        }
        if t > self.localise_after {
            let e = truth.pose.distance_to([est.x, est.y]);
            let y = wrap_angle(est.yaw - truth.pose.yaw).abs();
            self.sq_pos += e * e;
            self.sq_yaw += y * y;
            self.n += 1;
            self.max_pos = self.max_pos.max(e);
            self.max_yaw = self.max_yaw.max(y);
        }
        if status.is_final() && self.declared_at.is_none() {
            self.declared_at = Some(t);
        }
        self.status = status.clone();

        let stopped =
            truth.linvel.xy().norm() < STOPPED_SPEED && truth.angvel.z.abs() < STOPPED_YAW_RATE;
        if stopped {
            self.stopped_since.get_or_insert(t);
        } else {
            self.stopped_since = None;
        }
        let at_goal = truth.pose.distance_to(self.goal) <= self.tolerance;
        if !at_goal {
            self.arrived_at = None;
        } else if stopped && self.arrived_at.is_none() {
            self.arrived_at = Some(t);
        }
        if self.reached_at.is_none()
            && let Some(a) = self.arrived_at
            && t - a >= REACHED_HOLD
        {
            self.reached_at = Some(a);
        }
    }

    /// The run has settled: truly reached (and held), or the stack has declared a final status
    /// and the robot has truly been at rest for `REST_HOLD` seconds since.
    pub(super) fn settled(&self) -> bool {
        if self.reached_at.is_some() {
            return true;
        }
        match (self.declared_at, self.stopped_since) {
            (Some(_), Some(s)) => self.time - s >= REST_HOLD,
            _ => false,
        }
    }

    /// Where the robot is at rest, if it is (for the truth search).
    pub(super) fn at_rest(&self) -> bool {
        self.stopped_since
            .is_some_and(|s| self.time - s >= REST_HOLD)
    }

    pub(super) fn gave_up(&self) -> bool {
        matches!(self.status, NavStatus::Unreachable(_))
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn finish(
        self,
        truth: &Truth,
        collisions: &[Collision],
        sim_time: f64,
        wall_time: f64,
        plans: u32,
        accepted: u64,
        rejected: u64,
        shortest_path: Option<f64>,
        true_reach: TrueReach,
    ) -> Metrics {
        let n = self.n.max(1) as f64;
        let goal_distance = truth.pose.distance_to(self.goal);
        let speed = truth.linvel.xy().norm();
        let outcome = match (self.reached_at, self.stopped_since) {
            (Some(at), _) => Outcome::Reached { at },
            (None, Some(since)) if self.time - since >= REST_HOLD => Outcome::AtRest {
                since,
                goal_distance,
            },
            _ => Outcome::Unsettled {
                goal_distance,
                speed,
            },
        };
        Metrics {
            outcome,
            status: self.status,
            declared_at: self.declared_at,
            true_reach,
            sim_time,
            wall_time,
            real_time_factor: if wall_time > 0.0 {
                sim_time / wall_time
            } else {
                f64::INFINITY
            },
            path_length: self.path_length,
            shortest_path,
            collisions: collisions.to_vec(),
            min_clearance: self.min_clearance,
            position_rms: (self.sq_pos / n).sqrt(),
            position_max: self.max_pos,
            heading_rms: (self.sq_yaw / n).sqrt(),
            heading_max: self.max_yaw,
            localised_at: self.localised_at,
            final_speed: speed,
            final_goal_distance: goal_distance,
            plans,
            bearings_accepted: accepted,
            bearings_rejected: rejected,
        }
    }
}

/// The scenario's judgement of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// Did the run meet every expectation?
    pub pass: bool,
    /// One sentence per expectation that was not met.
    pub failures: Vec<String>,
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.pass {
            write!(f, "PASS")
        } else {
            write!(f, "FAIL: {}", self.failures.join("; "))
        }
    }
}

/// What the stack said, for the messages.
fn said(m: &Metrics) -> String {
    let at = m
        .declared_at
        .map_or(String::new(), |t| format!(" at {t:.1} s"));
    match &m.status {
        NavStatus::Unreachable(why) => {
            format!("the stack declared the goal unreachable{at} ({why})")
        }
        s => format!("the stack said {}{at}", s.name()),
    }
}

/// Judge the metrics against the world's `[expect]`; an interrupted run fails.
pub fn verdict(world: &World, m: &Metrics, interrupted: bool) -> Verdict {
    let ex = &world.expect;
    let mut fails = Vec::new();
    if interrupted {
        fails.push("the run was interrupted".to_string());
    }
    match ex.outcome {
        ExpectedOutcome::Reached => match m.outcome {
            Outcome::Reached { at } if at > ex.within_s => fails.push(format!(
                "reached the goal at {at:.1} s, later than {:.1} s",
                ex.within_s
            )),
            Outcome::Reached { .. } => {}
            ref o => {
                let mut msg = format!("expected to reach the goal; truly {o}; {}", said(m));
                if let TrueReach::Path(len) = m.true_reach {
                    msg.push_str(&format!(
                        "; gave up on a reachable goal ({len:.1} m path from where it stopped)"
                    ));
                }
                fails.push(msg);
            }
        },
        ExpectedOutcome::Unreachable => {
            if !matches!(m.status, NavStatus::Unreachable(_)) {
                fails.push(format!(
                    "expected the goal reported unreachable; {}; truly {}",
                    said(m),
                    m.outcome
                ));
            }
            match m.outcome {
                Outcome::AtRest { since, .. } => {
                    let when = since.max(m.declared_at.unwrap_or(since));
                    if when > ex.within_s {
                        fails.push(format!(
                            "stopped and reported unreachable only at {when:.1} s, later than {:.1} s",
                            ex.within_s
                        ));
                    }
                }
                Outcome::Reached { at } => fails.push(format!(
                    "reached the goal at {at:.1} s, which the world expects unreachable"
                )),
                Outcome::Unsettled { speed, .. } => fails.push(format!(
                    "did not come to rest: {speed:.2} m/s at the end, or stopped for less than {REST_HOLD:.0} s"
                )),
            }
            match m.true_reach {
                TrueReach::Path(len) => fails.push(format!(
                    "gave up on a reachable goal: a collision-free path of {len:.1} m exists from where it stopped (true occupancy, real footprint, {:.2} m clearance)",
                    ex.min_clearance
                )),
                TrueReach::NotChecked if matches!(m.status, NavStatus::Unreachable(_)) => fails
                    .push("the goal's true reachability was not checked (the robot never came to rest)".into()),
                _ => {}
            }
        }
    }
    if m.collisions.len() > ex.max_collisions as usize {
        let first = &m.collisions[0];
        fails.push(format!(
            "{} collision(s), allowed {}; first with {} at {:.1} s",
            m.collisions.len(),
            ex.max_collisions,
            first.with,
            first.time
        ));
    }
    if m.min_clearance < ex.min_clearance {
        fails.push(format!(
            "minimum clearance {:.3} m below {:.3} m",
            m.min_clearance, ex.min_clearance
        ));
    }
    if m.position_max > ex.max_position_error {
        fails.push(format!(
            "localisation error reached {:.1} mm after {:.0} s, allowed {:.1} mm",
            m.position_max * 1e3,
            ex.localise_within_s,
            ex.max_position_error * 1e3
        ));
    }
    if m.heading_max > ex.max_heading_error {
        fails.push(format!(
            "heading error reached {:.2} deg after {:.0} s, allowed {:.2} deg",
            m.heading_max.to_degrees(),
            ex.localise_within_s,
            ex.max_heading_error.to_degrees()
        ));
    }
    Verdict {
        pass: fails.is_empty(),
        failures: fails,
    }
}
