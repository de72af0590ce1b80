//! The collision monitor: the last gate between the controller and the wheels, independent of
//! the costmap and the planner, as Nav2's collision monitor. It holds the latest obstacle
//! evidence (the newest frame's stereo and DROID points at obstacle height that the factory
//! model does not explain, once the frame's latency has passed) and checks the command against
//! three zones on the robot's real rectangular footprint, in the robot frame:
//!
//! - **stop**: the footprint grown by `stop_ahead` in the direction of travel and `side_margin`
//!   either side; `min_points` points in it stop motion towards them (the robot may still back
//!   away from points ahead);
//! - **slowdown**: the footprint grown by `slowdown_ahead` and `slowdown_side`; points in it scale
//!   the command by `slowdown_ratio`;
//! - **approach**: the footprint carried forward along the command (v, w) for
//!   `time_before_collision` seconds; if it would meet the points at time t, the command is
//!   scaled by t / time_before_collision, so that the robot never drives into something sooner
//!   than that (a turn on the spot beside a box is checked the same way: the rectangle swept, not
//!   a circle).
//!
//! Points on a moving object that perception follows (`perception::motion`, handed over with
//! [`Monitor::observe_objects`]) are checked where they were seen *and* where they will be: carried
//! on at the object's velocity from their capture to now (the frame's latency) and on through
//! the approach horizon. A trolley crossing towards the path is met by the approach zone before
//! it reaches the footprint's line; a prediction only adds evidence, never takes a seen point
//! away, so a wrong velocity cannot hide what stands there.
//!
//! The monitor may brake harder than the controller's comfort limit, but never harder than
//! `stop_decel` (3 m/s²), in any zone: a slowdown or approach cut applied at once from full speed
//! braked at 4 m/s² and more while turning, which slipped the wheels and the odometry with them
//! (heading errors of 1.2-1.8° on 7 of 20 seeds of `crossing_trolley`, found by a 20-seed sweep);
//! a cut keeps the commanded arc while it ramps down.
//! The monitor reports which zone acted; the recorder logs it.

use super::yielding::MovingObstacle;
use crate::math::Pose2;

/// A point of evidence in the robot frame: where it was seen, and its velocity (zero unless it
/// lies on a moving object).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Local {
    seen: [f64; 2],
    velocity: [f64; 2],
}

impl Local {
    /// Where it will be `t` seconds after its capture.
    fn at(&self, t: f64) -> [f64; 2] {
        [
            self.seen[0] + self.velocity[0] * t,
            self.seen[1] + self.velocity[1] * t,
        ]
    }

    /// Does it move?
    fn moving(&self) -> bool {
        self.velocity != [0.0, 0.0]
    }
}

/// The collision monitor's settings: the robot file's `[safety]` as written (every key
/// optional, these defaults for the missing ones; `Robot::load` checks their ranges).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonitorParams {
    /// Whether the monitor gates the commands at all.
    pub enabled: bool,
    /// The stop zone reaches this far beyond the footprint in the direction of travel, metres.
    pub stop_ahead: f64,
    /// The stop and approach zones' margin either side of the footprint, metres.
    pub side_margin: f64,
    /// The slowdown zone reaches this far beyond the footprint ahead, metres.
    pub slowdown_ahead: f64,
    /// ... and this far either side, metres.
    pub slowdown_side: f64,
    /// Points in the slowdown zone scale the command by this.
    pub slowdown_ratio: f64,
    /// The approach zone: seconds of travel on the current command within which the footprint
    /// may not meet a point (Nav2's default, 1.2 s).
    pub time_before_collision: f64,
    /// Points a zone needs before it acts (one wrong stereo match must not stop the robot).
    pub min_points: usize,
    /// Evidence older than this since its capture no longer counts, seconds.
    pub max_age_s: f64,
    /// The hardest any zone may brake, m/s² (above the controller's comfort limit, below what
    /// slips the wheels).
    pub stop_decel: f64,
    /// Check the points on moving objects also where they will be (false: only where seen).
    pub predict_movers: bool,
    /// A point within an object's extent plus this, where the object was at the point's
    /// capture, lies on it, metres.
    pub object_margin: f64,
}

impl Default for MonitorParams {
    fn default() -> Self {
        MonitorParams {
            enabled: true,
            stop_ahead: 0.3,
            side_margin: 0.05,
            slowdown_ahead: 0.8,
            slowdown_side: 0.15,
            slowdown_ratio: 0.5,
            time_before_collision: 1.2,
            min_points: 3,
            max_age_s: 0.35,
            stop_decel: 3.0,
            predict_movers: true,
            object_margin: 0.2,
        }
    }
}

/// Which zone acted on a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Zone {
    /// None: the command went through unchanged.
    #[default]
    Clear,
    /// The approach zone scaled the command.
    Approach,
    /// The slowdown zone scaled it.
    Slowdown,
    /// The stop zone stopped it.
    Stop,
}

impl Zone {
    /// The zone's name for reports and the recording.
    pub fn name(self) -> &'static str {
        match self {
            Zone::Clear => "clear",
            Zone::Approach => "approach",
            Zone::Slowdown => "slowdown",
            Zone::Stop => "stop",
        }
    }

    /// A number per zone for the recording's time series (0 clear .. 3 stop).
    pub fn level(self) -> f64 {
        match self {
            Zone::Clear => 0.0,
            Zone::Approach => 1.0,
            Zone::Slowdown => 2.0,
            Zone::Stop => 3.0,
        }
    }
}

/// What the monitor did to one command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Action {
    /// The zone that acted.
    pub zone: Zone,
    /// Points in the acting zone (for the approach: in the footprint where it meets them).
    pub points: usize,
    /// The factor the command was scaled by (0 for a stop, 1 when clear).
    pub scale: f64,
}

/// The collision monitor: the latest evidence and the zones.
#[derive(Debug, Clone)]
pub struct Monitor {
    /// Its settings.
    pub params: MonitorParams,
    /// The robot's footprint: rear and front (metres along x from the robot origin), half width.
    rear: f64,
    front: f64,
    half_width: f64,
    /// The latest frame's obstacle points (world x, y) and the time it was captured.
    points: Vec<[f64; 2]>,
    captured: f64,
    /// The moving objects perception follows, as last handed over.
    objects: Vec<MovingObstacle>,
    /// What it did on the last command.
    pub last: Action,
    /// Commands it stopped and scaled, so far.
    pub stops: u64,
    /// Commands it scaled without stopping, so far.
    pub slowdowns: u64,
}

impl Monitor {
    /// A monitor for the footprint `(rear, front, half_width)` (robot frame, metres).
    pub fn new(params: MonitorParams, footprint: (f64, f64, f64)) -> Monitor {
        Monitor {
            params,
            rear: footprint.0,
            front: footprint.1,
            half_width: footprint.2,
            points: Vec::new(),
            captured: f64::NEG_INFINITY,
            objects: Vec::new(),
            last: Action {
                scale: 1.0,
                ..Action::default()
            },
            stops: 0,
            slowdowns: 0,
        }
    }

    /// The newest evidence: obstacle points (world x, y) of a frame captured at `captured`.
    /// It replaces what the monitor held.
    pub fn observe(&mut self, captured: f64, points: Vec<[f64; 2]>) {
        if captured >= self.captured {
            self.points = points;
            self.captured = captured;
        }
    }

    /// The moving objects of the newest frame: the points seen on them are checked where they
    /// will be, too. They replace the earlier ones.
    pub fn observe_objects(&mut self, objects: Vec<MovingObstacle>) {
        if self.params.predict_movers {
            self.objects = objects;
        }
    }

    /// The evidence it holds, if still fresh at `now`.
    fn fresh(&self, now: f64) -> &[[f64; 2]] {
        if now - self.captured <= self.params.max_age_s {
            &self.points
        } else {
            &[]
        }
    }

    /// Count the points (robot frame) inside the footprint grown by `ahead` in the direction
    /// `dir` (+1 forward, -1 back, 0 neither) and `side` either side.
    /// A point counts where it was seen or, on a moving object, where it is `lead` seconds after
    /// its capture.
    fn count_in(&self, local: &[Local], lead: f64, dir: f64, ahead: f64, side: f64) -> usize {
        let (x0, x1) = (
            self.rear - if dir < 0.0 { ahead } else { 0.0 },
            self.front + if dir > 0.0 { ahead } else { 0.0 },
        );
        let hw = self.half_width + side;
        let inside = |p: [f64; 2]| p[0] >= x0 && p[0] <= x1 && p[1].abs() <= hw;
        local
            .iter()
            .filter(|q| inside(q.seen) || (q.moving() && inside(q.at(lead))))
            .count()
    }

    /// The first time (seconds) within the approach horizon at which the footprint, carried
    /// along (v, w) from the robot origin, holds `min_points` of the points (each where it was
    /// seen or, on a moving object, where it will be then: `lead` seconds after its capture is
    /// now); None if never.
    fn time_to_collision(
        &self,
        local: &[Local],
        lead: f64,
        v: f64,
        w: f64,
    ) -> Option<(f64, usize)> {
        let p = &self.params;
        let horizon = p.time_before_collision;
        // Steps of at most 2 cm of travel at the footprint's far corner.
        let reach = self.front.max(-self.rear).hypot(self.half_width);
        // Fast enough to cover 2 cm steps, also of a moving point towards a standing robot.
        let closing = local
            .iter()
            .map(|q| q.velocity[0].hypot(q.velocity[1]))
            .fold(0.0, f64::max);
        let speed = v.abs() + w.abs() * reach + closing;
        if speed < 1e-6 {
            return None;
        }
        let n = ((speed * horizon / 0.02).ceil() as usize).clamp(1, 400);
        let dt = horizon / n as f64;
        for k in 1..=n {
            let t = k as f64 * dt;
            // Exact arc of the unicycle.
            let th = w * t;
            let (x, y) = if w.abs() < 1e-9 {
                (v * t, 0.0)
            } else {
                (v / w * th.sin(), v / w * (1.0 - th.cos()))
            };
            let at = Pose2::new(x, y, th);
            let hw = self.half_width + p.side_margin;
            let within = |q: [f64; 2]| {
                let l = at.inverse_transform_point(q);
                l[0] >= self.rear && l[0] <= self.front && l[1].abs() <= hw
            };
            let inside = local
                .iter()
                .filter(|q| within(q.seen) || (q.moving() && within(q.at(lead + t))))
                .count();
            if inside >= p.min_points {
                return Some((t, inside));
            }
        }
        None
    }

    /// The fresh evidence at `now` in the frame of the robot at `pose`: each point with the
    /// velocity of the moving object it lies on (within the object's extent where the object
    /// was at the point's capture), or none.
    fn local(&self, pose: &Pose2, now: f64) -> Vec<Local> {
        let (c, s) = (pose.yaw.cos(), pose.yaw.sin());
        self.fresh(now)
            .iter()
            .map(|q| {
                let on = self.objects.iter().find(|o| {
                    let at = o.at(self.captured);
                    (q[0] - at[0]).hypot(q[1] - at[1]) <= o.radius + self.params.object_margin
                });
                let velocity = on.map_or([0.0, 0.0], |o| {
                    // Into the robot frame: rotated by -yaw.
                    let [vx, vy] = o.velocity;
                    [c * vx + s * vy, -s * vx + c * vy]
                });
                Local {
                    seen: pose.inverse_transform_point(*q),
                    velocity,
                }
            })
            .collect()
    }

    /// Gate the command (v, w) (m/s, rad/s) of a robot at `pose` at time `now`: returns the
    /// command to send and records the zone that acted in [`Monitor::last`].
    /// `current_v` is the forward speed last commanded (a stop brakes from it at `stop_decel`).
    pub fn gate(
        &mut self,
        pose: &Pose2,
        now: f64,
        (v, w): (f64, f64),
        current_v: f64,
        dt: f64,
    ) -> (f64, f64) {
        let p = self.params.clone();
        let mut act = Action {
            scale: 1.0,
            ..Action::default()
        };
        if !p.enabled {
            self.last = act;
            return (v, w);
        }
        let local = self.local(pose, now);
        let lead = now - self.captured;
        let dir = if v > 1e-3 {
            1.0
        } else if v < -1e-3 {
            -1.0
        } else {
            0.0
        };
        let command = (v, w);
        let (mut v, mut w) = (v, w);
        let stop = self.count_in(&local, lead, dir, p.stop_ahead, p.side_margin);
        if dir != 0.0 && stop >= p.min_points {
            act = Action {
                zone: Zone::Stop,
                points: stop,
                scale: 0.0,
            };
            // Brake as hard as the stop allows, and hold no turn while braking.
            let dv = p.stop_decel * dt;
            v = if current_v > 0.0 {
                (current_v - dv).max(0.0)
            } else {
                (current_v + dv).min(0.0)
            };
            w = 0.0;
        } else {
            let slow = self.count_in(&local, lead, dir, p.slowdown_ahead, p.slowdown_side);
            if dir != 0.0 && slow >= p.min_points {
                act = Action {
                    zone: Zone::Slowdown,
                    points: slow,
                    scale: p.slowdown_ratio,
                };
                v *= p.slowdown_ratio;
                w *= p.slowdown_ratio;
            }
            if let Some((t, n)) = self.time_to_collision(&local, lead, v, w) {
                let s = t / p.time_before_collision;
                if act.zone == Zone::Clear || s * act.scale < act.scale {
                    act = Action {
                        zone: Zone::Approach,
                        points: n,
                        scale: s * act.scale,
                    };
                }
                v *= s;
                w *= s;
            }
            // No cut brakes harder than a stop may: a cut at once from full speed slips the
            // wheels (and the odometry with them). The turn keeps the commanded arc.
            let floor = current_v - p.stop_decel * dt;
            if act.zone != Zone::Clear && dir > 0.0 && v < floor {
                let (v0, w0) = command;
                v = floor.min(v0);
                w = if v0.abs() > 1e-3 { w0 * v / v0 } else { w };
            }
        }
        match act.zone {
            Zone::Stop => self.stops += 1,
            Zone::Slowdown | Zone::Approach => self.slowdowns += 1,
            Zone::Clear => {}
        }
        self.last = act;
        (v, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped AGV's footprint: 0.2 m behind the axle to 0.6 m ahead, 0.35 m either side.
    fn monitor() -> Monitor {
        Monitor::new(MonitorParams::default(), (-0.2, 0.6, 0.35))
    }

    fn cluster(x: f64, y: f64) -> Vec<[f64; 2]> {
        (0..5).map(|k| [x + 0.01 * k as f64, y]).collect()
    }

    #[test]
    fn a_box_in_the_stop_zone_stops_forward_motion_but_not_backing_away() {
        let mut m = monitor();
        let pose = Pose2::new(2.0, 1.0, 0.0);
        // 0.2 m ahead of the front, on the centre line.
        m.observe(0.0, cluster(2.0 + 0.8, 1.0));
        let (v, w) = m.gate(&pose, 0.1, (1.0, 0.2), 1.0, 0.05);
        assert_eq!(m.last.zone, Zone::Stop);
        let decel = MonitorParams::default().stop_decel;
        assert!((v - (1.0 - decel * 0.05)).abs() < 1e-12 && w == 0.0);
        // Backing away is let through.
        let (v, _) = m.gate(&pose, 0.1, (-0.1, 0.0), 0.0, 0.05);
        assert_eq!((m.last.zone, v), (Zone::Clear, -0.1));
        // Stale evidence (older than max_age_s) no longer acts.
        let (v, _) = m.gate(&pose, 0.5, (1.0, 0.0), 1.0, 0.05);
        assert_eq!((m.last.zone, v), (Zone::Clear, 1.0));
    }

    #[test]
    fn fewer_points_than_the_minimum_do_not_act() {
        let mut m = monitor();
        let pose = Pose2::default();
        m.observe(0.0, vec![[0.7, 0.0], [0.71, 0.0]]);
        m.gate(&pose, 0.0, (1.0, 0.0), 1.0, 0.05);
        assert_eq!(m.last.zone, Zone::Clear);
    }

    #[test]
    fn the_approach_zone_scales_the_speed_to_the_time_before_collision() {
        let mut m = monitor();
        let pose = Pose2::default();
        // 0.6 m beyond the front, straight ahead: met after 0.6 s at 1 m/s, so half speed.
        m.observe(0.0, cluster(1.2, 0.0));
        let (v, _) = m.gate(&pose, 0.0, (1.0, 0.0), 0.5, 0.05);
        assert_eq!(m.last.zone, Zone::Slowdown);
        // In the slowdown zone (within 0.8 m) at half speed, met after 1.2 s: not scaled again.
        assert!((v - 0.5).abs() < 0.03, "{v}");
        // From full speed the cut ramps down at stop_decel, on the commanded arc.
        let decel = MonitorParams::default().stop_decel;
        let (v, w) = m.gate(&pose, 0.0, (1.0, 0.4), 1.0, 0.05);
        assert_eq!(m.last.zone, Zone::Slowdown);
        assert!((v - (1.0 - decel * 0.05)).abs() < 1e-12, "{v}");
        assert!((w / v - 0.4).abs() < 1e-12, "{w}");
        // Far out of both zones, 1.5 m beyond the front at 1 m/s: approach only, 1.5/... not met
        // within 1.2 s.
        m.observe(0.0, cluster(2.1, 0.0));
        let (v, _) = m.gate(&pose, 0.0, (1.0, 0.0), 1.0, 0.05);
        assert_eq!((m.last.zone, v), (Zone::Clear, 1.0));
        // 1.0 m beyond the front: met after 1.0 s at 1 m/s (the third point of the cluster,
        // 2 cm further, after 1.02 s), scaled to about 1/1.2.
        m.observe(0.0, cluster(1.6, 0.0));
        let (v, _) = m.gate(&pose, 0.0, (1.0, 0.0), 1.0, 0.05);
        assert_eq!(m.last.zone, Zone::Approach);
        assert!((v - 1.02 / 1.2).abs() < 0.03, "{v}");
    }

    fn mover(position: [f64; 2], velocity: [f64; 2], time: f64) -> MovingObstacle {
        MovingObstacle {
            id: 1,
            position,
            velocity,
            radius: 0.3,
            time,
        }
    }

    #[test]
    fn points_on_a_moving_object_are_checked_where_they_will_be() {
        // A trolley 1.5 m ahead and 1.0 m to the left, crossing towards the path at 1 m/s; the
        // robot drives straight at 1 m/s. Where seen, its points never enter the swept footprint
        // (0.4 m either side); carried on, they meet its front after about 0.9 s.
        let pose = Pose2::new(2.0, 1.0, 0.0);
        let seen = cluster(3.5, 2.0);
        let mut still = monitor();
        still.observe(0.0, seen.clone());
        let (v, _) = still.gate(&pose, 0.1, (1.0, 0.0), 1.0, 0.05);
        assert_eq!(
            (still.last.zone, v),
            (Zone::Clear, 1.0),
            "a standing trolley is passed"
        );
        let mut m = monitor();
        m.observe(0.0, seen.clone());
        m.observe_objects(vec![mover([3.52, 2.0], [0.0, -1.0], 0.0)]);
        let (v, _) = m.gate(&pose, 0.1, (1.0, 0.0), 1.0, 0.05);
        assert_eq!(m.last.zone, Zone::Approach);
        // Met about 0.92 s from now (its third point, 1.52 m ahead, reaches the front then),
        // which would scale it to 0.77; no cut brakes harder than the stop deceleration, so
        // 0.85 on this tick.
        let floor = 1.0 - MonitorParams::default().stop_decel * 0.05;
        assert!((v - floor).abs() < 1e-9, "{v}");
        let (v, _) = m.gate(&pose, 0.1, (1.0, 0.0), 0.5, 0.05);
        assert!((v - 0.92 / 1.2).abs() < 0.03, "{v}");
        // The same trolley moving away from the path: clear.
        m.observe_objects(vec![mover([3.52, 2.0], [0.0, 1.0], 0.0)]);
        m.gate(&pose, 0.1, (1.0, 0.0), 1.0, 0.05);
        assert_eq!(m.last.zone, Zone::Clear);
        // A prediction never hides a seen point: a box in the stop zone that a wrong track says
        // is leaving still stops the robot.
        m.observe(0.0, cluster(2.0 + 0.8, 1.0));
        m.observe_objects(vec![mover([2.82, 1.0], [0.0, 2.0], 0.0)]);
        m.gate(&pose, 0.1, (1.0, 0.0), 1.0, 0.05);
        assert_eq!(m.last.zone, Zone::Stop);
        // Standing still, whatever comes, a stop command goes through as a stop.
        m.observe(0.0, cluster(3.5, 1.0));
        m.observe_objects(vec![mover([3.52, 1.0], [-1.0, 0.0], 0.0)]);
        let (v, w) = m.gate(&pose, 0.1, (0.0, 0.0), 0.0, 0.05);
        assert_eq!((v, w), (0.0, 0.0));
        // The latency is made up: a trolley seen 0.2 m beyond the stop zone, coming at 1 m/s,
        // captured 0.3 s ago, is in the stop zone now.
        m.observe(0.0, cluster(2.0 + 0.6 + 0.3 + 0.2, 1.0));
        m.observe_objects(vec![mover([3.12, 1.0], [-1.0, 0.0], 0.0)]);
        m.gate(&pose, 0.3, (0.5, 0.0), 0.5, 0.05);
        assert_eq!(m.last.zone, Zone::Stop);
        // ... and not with the prediction off.
        let mut off = Monitor::new(
            MonitorParams {
                predict_movers: false,
                ..MonitorParams::default()
            },
            (-0.2, 0.6, 0.35),
        );
        off.observe(0.0, cluster(2.0 + 0.6 + 0.3 + 0.2, 1.0));
        off.observe_objects(vec![mover([3.12, 1.0], [-1.0, 0.0], 0.0)]);
        off.gate(&pose, 0.3, (0.5, 0.0), 0.5, 0.05);
        assert_ne!(off.last.zone, Zone::Stop);
    }

    #[test]
    fn turns_and_passes_are_checked_with_the_rectangle_swept() {
        let mut m = monitor();
        let pose = Pose2::default();
        // A box 0.1 m out from the side, level with the front: turning left on the spot, the
        // front corner sweeps into it after about 0.1 rad, so the turn is slowed hard.
        m.observe(0.0, cluster(0.45, 0.45));
        let (_, w) = m.gate(&pose, 0.0, (0.0, 1.0), 0.0, 0.05);
        assert_eq!(m.last.zone, Zone::Approach);
        assert!(w < 0.2, "{w}");
        // Turning right, away from it, the same box is never met.
        let (_, w) = m.gate(&pose, 0.0, (0.0, -1.0), 0.0, 0.05);
        assert_eq!((m.last.zone, w), (Zone::Clear, -1.0));
        // Driving straight past a box 0.2 m beside the footprint: clear, though it lies within
        // the circumscribed circle (0.69 m) a circular robot model would stop for.
        m.observe(0.0, cluster(0.2, 0.55));
        m.gate(&pose, 0.0, (1.0, 0.0), 1.0, 0.05);
        assert_eq!(m.last.zone, Zone::Clear);
    }
}
