//! Scoring a run against truth, and the verdict against the world's expectations.

use std::fmt;

use crate::math::{Pose2, wrap_angle};
use crate::nav::NavStatus;
use crate::sim::{Collision, Truth};
use crate::world::{ExpectedOutcome, World};

/// What a run achieved, measured against truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    pub status: NavStatus,
    /// Sim time at which the mission ended (reached or declared unreachable).
    pub end_time: Option<f64>,
    pub sim_time: f64,
    pub wall_time: f64,
    /// Sim seconds per wall second.
    pub real_time_factor: f64,
    /// Distance the robot truly travelled, metres.
    pub path_length: f64,
    pub collisions: Vec<Collision>,
    /// Smallest chassis clearance over the run, metres.
    pub min_clearance: f64,
    /// Localisation error statistics over ticks once localised.
    pub position_rms: f64,
    pub position_max: f64,
    pub heading_rms: f64,
    pub heading_max: f64,
    pub localised_at: Option<f64>,
    /// Speed at the end of the run, m/s.
    pub final_speed: f64,
    pub final_goal_distance: f64,
    pub plans: u32,
    pub bearings_accepted: u64,
    pub bearings_rejected: u64,
}

impl Metrics {
    /// Named scalars for the recording's summary. Nothing measured on the wall clock goes in:
    /// a recording must be the same for the same seed.
    pub fn summary(&self) -> Vec<(String, f64)> {
        vec![
            ("sim_time_s".into(), self.sim_time),
            ("path_length_m".into(), self.path_length),
            ("collisions".into(), self.collisions.len() as f64),
            ("min_clearance_m".into(), self.min_clearance),
            ("position_rms_m".into(), self.position_rms),
            ("position_max_m".into(), self.position_max),
            ("heading_rms_deg".into(), self.heading_rms.to_degrees()),
            ("heading_max_deg".into(), self.heading_max.to_degrees()),
        ]
    }
}

pub(super) struct Tracker {
    goal: [f64; 2],
    last: Option<[f64; 2]>,
    path_length: f64,
    min_clearance: f64,
    sq_pos: f64,
    sq_yaw: f64,
    n: u64,
    max_pos: f64,
    max_yaw: f64,
    localised_at: Option<f64>,
    end_time: Option<f64>,
    status: NavStatus,
}

impl Tracker {
    pub(super) fn new(world: &World) -> Self {
        Self {
            goal: world.mission.goal(),
            last: None,
            path_length: 0.0,
            min_clearance: f64::INFINITY,
            sq_pos: 0.0,
            sq_yaw: 0.0,
            n: 0,
            max_pos: 0.0,
            max_yaw: 0.0,
            localised_at: None,
            end_time: None,
            status: NavStatus::Localising,
        }
    }

    pub(super) fn tick(
        &mut self,
        truth: &Truth,
        est: &Pose2,
        localised: bool,
        clearance: f64,
        status: &NavStatus,
    ) {
        let p = [truth.pose.x, truth.pose.y];
        if let Some(l) = self.last {
            self.path_length += (p[0] - l[0]).hypot(p[1] - l[1]);
        }
        self.last = Some(p);
        self.min_clearance = self.min_clearance.min(clearance);
        if localised && self.localised_at.is_none() {
            self.localised_at = Some(truth.time);
        }
        if self.localised_at.is_some() {
            let e = truth.pose.distance_to([est.x, est.y]);
            let y = wrap_angle(est.yaw - truth.pose.yaw).abs();
            self.sq_pos += e * e;
            self.sq_yaw += y * y;
            self.n += 1;
            self.max_pos = self.max_pos.max(e);
            self.max_yaw = self.max_yaw.max(y);
        }
        if status.is_final() && self.end_time.is_none() {
            self.end_time = Some(truth.time);
        }
        self.status = status.clone();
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
    ) -> Metrics {
        let n = self.n.max(1) as f64;
        Metrics {
            status: self.status,
            end_time: self.end_time,
            sim_time,
            wall_time,
            real_time_factor: if wall_time > 0.0 {
                sim_time / wall_time
            } else {
                f64::INFINITY
            },
            path_length: self.path_length,
            collisions: collisions.to_vec(),
            min_clearance: self.min_clearance,
            position_rms: (self.sq_pos / n).sqrt(),
            position_max: self.max_pos,
            heading_rms: (self.sq_yaw / n).sqrt(),
            heading_max: self.max_yaw,
            localised_at: self.localised_at,
            final_speed: truth.linvel.xy().norm(),
            final_goal_distance: truth.pose.distance_to(self.goal),
            plans,
            bearings_accepted: accepted,
            bearings_rejected: rejected,
        }
    }
}

/// The scenario's judgement of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub pass: bool,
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

pub fn verdict(world: &World, m: &Metrics, interrupted: bool) -> Verdict {
    let ex = &world.expect;
    let mut fails = Vec::new();
    if interrupted {
        fails.push("the run was interrupted".to_string());
    }
    let in_time = m.end_time.is_some_and(|t| t <= ex.within_s);
    match ex.outcome {
        ExpectedOutcome::Reached => {
            if m.status != NavStatus::Reached {
                fails.push(format!(
                    "expected to reach the goal, ended {} {:.2} m from it",
                    m.status.name(),
                    m.final_goal_distance
                ));
            } else if !in_time {
                fails.push(format!(
                    "reached the goal at {:.1} s, later than {:.1} s",
                    m.end_time.unwrap_or(f64::NAN),
                    ex.within_s
                ));
            }
        }
        ExpectedOutcome::Unreachable => {
            if !matches!(m.status, NavStatus::Unreachable(_)) {
                fails.push(format!(
                    "expected the goal reported unreachable, ended {}",
                    m.status.name()
                ));
            } else if !in_time {
                fails.push(format!(
                    "reported unreachable only after {:.1} s",
                    ex.within_s
                ));
            }
            if m.final_speed > 0.05 {
                fails.push(format!("did not stop: {:.2} m/s at the end", m.final_speed));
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
    if m.localised_at.is_none() {
        fails.push("never localised".into());
    }
    if m.position_max > ex.max_position_error {
        fails.push(format!(
            "localisation error reached {:.1} mm, allowed {:.1} mm",
            m.position_max * 1e3,
            ex.max_position_error * 1e3
        ));
    }
    if m.heading_max > ex.max_heading_error {
        fails.push(format!(
            "heading error reached {:.2} deg, allowed {:.2} deg",
            m.heading_max.to_degrees(),
            ex.max_heading_error.to_degrees()
        ));
    }
    Verdict {
        pass: fails.is_empty(),
        failures: fails,
    }
}
