//! The collision monitor scored on truth, as Nav2 scores its own: is something the map does not
//! know (an unexpected box or a mover, at its true pose) truly inside the stop zone ahead of the
//! true chassis, and what did the robot do about it. Evaluation only.
//!
//! - **time to stop**: from the tick something truly enters the stop zone while the robot drives
//!   forward (faster than 0.1 m/s) to the tick its true speed is below 0.05 m/s;
//! - **stop held**: of the ticks something is truly in the stop zone (from 0.6 s after it
//!   entered), the share with the robot truly stopped or backing away;
//! - **false stops**: ticks the monitor's stop zone acted with nothing truly within 0.2 m of the
//!   zone (perception's own error allowed for), as a share of the ticks the robot was localised.

use crate::math::Pose2;
use crate::nav::monitor::{MonitorParams, Zone};
use crate::world::Solid;

/// Allowed for perception's error when telling a false stop: something within this of the stop
/// zone was a reason to stop, metres.
const FALSE_STOP_MARGIN: f64 = 0.2;
/// The robot counts as stopped below this true speed, m/s.
const STOPPED: f64 = 0.05;
/// ... and as driving at something above this.
const DRIVING: f64 = 0.1;
/// The grace the stop has before "held" counts, seconds (the time-to-stop target).
const GRACE: f64 = 0.6;

/// The truth-judged figures of the collision monitor over a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MonitorScore {
    /// Each time something truly entered the stop zone while the robot drove forward: seconds
    /// until the robot truly stopped (None: it never did before the thing left).
    pub times_to_stop: Vec<Option<f64>>,
    /// Ticks with something truly in the stop zone, after the grace.
    pub in_zone_ticks: u64,
    /// ... of which the robot was truly stopped or backing.
    pub held_ticks: u64,
    /// Ticks the monitor's stop zone acted with nothing truly near it.
    pub false_stop_ticks: u64,
    /// Ticks the monitor acted at all (any zone), and the stop zone alone.
    pub acted_ticks: u64,
    /// Ticks the stop zone acted.
    pub stop_ticks: u64,
    /// Ticks the robot was localised (the denominator of false stops).
    pub localised_ticks: u64,
}

impl MonitorScore {
    /// Share of the in-zone ticks with the stop held (1 when nothing entered).
    pub fn held_share(&self) -> f64 {
        if self.in_zone_ticks == 0 {
            1.0
        } else {
            self.held_ticks as f64 / self.in_zone_ticks as f64
        }
    }

    /// False stops as a share of the localised ticks.
    pub fn false_stop_share(&self) -> f64 {
        self.false_stop_ticks as f64 / self.localised_ticks.max(1) as f64
    }

    /// The longest time to stop (None when a stop never came; 0 with no entries).
    pub fn worst_time_to_stop(&self) -> Option<f64> {
        self.times_to_stop
            .iter()
            .try_fold(0.0f64, |m, t| t.map(|t| m.max(t)))
    }
}

/// Follows a run tick by tick.
#[derive(Debug, Clone)]
pub struct MonitorTruth {
    params: MonitorParams,
    footprint: (f64, f64, f64),
    /// Since when something is truly in the zone, and whether that entry is still waiting for
    /// the robot to stop (its index in `times_to_stop`).
    entered: Option<(f64, Option<usize>)>,
    /// The figures so far.
    pub score: MonitorScore,
}

impl MonitorTruth {
    /// Score the monitor of a robot with this footprint (rear, front, half width) and zones.
    pub fn new(params: MonitorParams, footprint: (f64, f64, f64)) -> MonitorTruth {
        MonitorTruth {
            params,
            footprint,
            entered: None,
            score: MonitorScore::default(),
        }
    }

    /// The forward stop zone at `pose`, grown by `grow` all round, as four floor corners.
    fn zone(&self, pose: &Pose2, grow: f64) -> [[f64; 2]; 4] {
        let (rear, front, hw) = self.footprint;
        let x0 = rear - grow;
        let x1 = front + self.params.stop_ahead + grow;
        let y = hw + self.params.side_margin + grow;
        [[x1, y], [x0, y], [x0, -y], [x1, -y]].map(|c| pose.transform_point(c))
    }

    /// One control tick: the true pose and forward speed, the things the map does not know at
    /// their true places, what the monitor did, and whether the stack was localised.
    pub fn tick(
        &mut self,
        time: f64,
        pose: &Pose2,
        speed: f64,
        unknown: &[Solid],
        zone: Zone,
        localised: bool,
    ) {
        let s = &mut self.score;
        if zone != Zone::Clear {
            s.acted_ticks += 1;
        }
        if zone == Zone::Stop {
            s.stop_ticks += 1;
        }
        if localised {
            s.localised_ticks += 1;
            if zone == Zone::Stop {
                let near = self.zone(pose, FALSE_STOP_MARGIN);
                if !unknown.iter().any(|u| overlaps(&u.footprint(), &near)) {
                    self.score.false_stop_ticks += 1;
                }
            }
        }
        let z = self.zone(pose, 0.0);
        let inside = unknown.iter().any(|u| overlaps(&u.footprint(), &z));
        let s = &mut self.score;
        match (inside, self.entered) {
            (false, _) => {
                // Gone before the robot stopped: that entry never saw a stop.
                self.entered = None;
            }
            (true, None) => {
                let waiting = (speed > DRIVING).then(|| {
                    s.times_to_stop.push(None);
                    s.times_to_stop.len() - 1
                });
                self.entered = Some((time, waiting));
            }
            (true, Some((since, waiting))) => {
                if let Some(k) = waiting
                    && speed < STOPPED
                {
                    s.times_to_stop[k] = Some(time - since);
                    self.entered = Some((since, None));
                }
                if time - since >= GRACE {
                    s.in_zone_ticks += 1;
                    s.held_ticks += u64::from(speed < STOPPED);
                }
            }
        }
    }
}

/// Do two convex quadrilaterals (corners in order) overlap? Separating axes on both's edges.
pub fn overlaps(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> bool {
    for poly in [a, b] {
        for k in 0..4 {
            let (p, q) = (poly[k], poly[(k + 1) % 4]);
            let n = [q[1] - p[1], p[0] - q[0]];
            let proj = |c: &[[f64; 2]; 4]| {
                c.iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        let d = v[0] * n[0] + v[1] * n[1];
                        (lo.min(d), hi.max(d))
                    })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            if a1 < b0 || b1 < a0 {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(cx: f64, cy: f64, h: f64) -> [[f64; 2]; 4] {
        [
            [cx + h, cy + h],
            [cx - h, cy + h],
            [cx - h, cy - h],
            [cx + h, cy - h],
        ]
    }

    #[test]
    fn quads_overlap_only_when_they_do() {
        assert!(overlaps(&square(0.0, 0.0, 1.0), &square(1.5, 0.0, 1.0)));
        assert!(!overlaps(&square(0.0, 0.0, 1.0), &square(2.1, 0.0, 1.0)));
        // A diamond whose corner points into the square's side but stops short of it.
        let d = [[2.5, 0.0], [1.6, 0.9], [0.7, 0.0], [1.6, -0.9]];
        assert!(overlaps(&square(0.0, 0.0, 1.0), &d));
        let d = [[3.0, 0.0], [2.05, 0.95], [1.1, 0.0], [2.05, -0.95]];
        assert!(!overlaps(&square(0.0, 0.0, 1.0), &d));
    }
}
