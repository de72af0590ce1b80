//! Path following: regulated pure pursuit (Macenski et al. 2023) for a differential drive.
//! Speed is cut on tight curvature, near obstacles and on the approach to the goal; a large
//! heading error is first turned out on the spot. Output respects the speed and acceleration
//! limits of the robot model.

use super::costmap::Costmap;
use super::lattice::Footprint;
use super::planner::Spin;
use crate::math::Pose2;
use crate::robot::Control;

#[derive(Debug, Clone, PartialEq)]
/// Parameters of the path [`Follower`] (a regulated pure-pursuit controller).
pub struct FollowerParams {
    /// Shortest lookahead distance, metres.
    pub min_lookahead: f64,
    /// Longest lookahead distance, metres.
    pub max_lookahead: f64,
    /// Lookahead grows with speed: seconds of travel.
    pub lookahead_time: f64,
    /// Turn on the spot when the lookahead point is further off the heading than this (radians).
    pub rotate_threshold: f64,
    /// Below this turning radius the speed is scaled down in proportion.
    pub regulated_radius: f64,
    /// Closer than this to an obstacle (metres from the robot centre), slow down.
    pub slow_distance: f64,
    /// The speed the approach to the goal is never slowed below, m/s.
    pub min_approach_speed: f64,
    /// Speed, yaw-rate and acceleration limits of the robot.
    pub limits: Control,
}

impl FollowerParams {
    /// The default tuning within the robot's `limits`.
    pub fn new(limits: &Control) -> Self {
        Self {
            min_lookahead: 0.6,
            max_lookahead: 1.4,
            lookahead_time: 1.2,
            rotate_threshold: 0.8,
            regulated_radius: 1.2,
            slow_distance: 0.9,
            min_approach_speed: 0.08,
            limits: limits.clone(),
        }
    }
}

#[derive(Debug, Clone)]
/// Follows a planned path with body velocity commands (v, w).
pub struct Follower {
    /// The controller's settings.
    pub params: FollowerParams,
    /// Last commanded body velocities.
    pub v: f64,
    /// Last commanded yaw rate, rad/s.
    pub w: f64,
    /// The most forward speed allowed this tick (the time-to-contact reflex's), m/s.
    pub speed_cap: Option<f64>,
    /// The chassis, and the margin (metres) a turn on the spot keeps it from the map's occupied
    /// cells; None turns without looking.
    pub footprint: Option<(Footprint, f64)>,
    closest: usize,
    /// The path's planned turns on the spot, the next one still to make, and (while making
    /// it) the turn left and the heading last seen.
    spins: Vec<Spin>,
    spin_next: usize,
    spinning: Option<(f64, f64)>,
}

/// A planned turn is made once the robot is this near its point (metres) ...
const SPIN_AT: f64 = 0.06;
/// ... and is done when this little of it is left (radians).
const SPIN_DONE: f64 = 0.03;

impl Follower {
    /// A follower at rest, at the start of no path.
    pub fn new(params: FollowerParams) -> Self {
        Self {
            params,
            v: 0.0,
            w: 0.0,
            speed_cap: None,
            footprint: None,
            closest: 0,
            spins: Vec::new(),
            spin_next: 0,
            spinning: None,
        }
    }

    /// A new path, with the turns on the spot it plans: restart the search for the closest
    /// point.
    pub fn reset_path(&mut self, spins: Vec<Spin>) {
        self.closest = 0;
        self.spins = spins;
        self.spin_next = 0;
        self.spinning = None;
    }

    /// The index of the path point nearest the robot, where following has got to.
    pub fn closest(&self) -> usize {
        self.closest
    }

    /// Distance from the robot to the path near where it is being followed.
    pub fn path_deviation(&self, pose: &Pose2, path: &[[f64; 2]]) -> f64 {
        path.get(self.closest)
            .map_or(f64::INFINITY, |p| pose.distance_to(*p))
    }

    /// Decelerate to a stop within the limits.
    pub fn stop(&mut self, dt: f64) -> (f64, f64) {
        self.ramp(0.0, 0.0, dt)
    }

    /// Move towards the body velocities (v, w) within the acceleration limits.
    pub fn toward(&mut self, v: f64, w: f64, dt: f64) -> (f64, f64) {
        self.ramp(v, w, dt)
    }

    fn ramp(&mut self, v: f64, w: f64, dt: f64) -> (f64, f64) {
        let l = &self.params.limits;
        let dv = (v - self.v).clamp(-l.max_accel * dt, l.max_accel * dt);
        let dw = (w - self.w).clamp(-l.max_yaw_accel * dt, l.max_yaw_accel * dt);
        self.v += dv;
        self.w += dw;
        (self.v, self.w)
    }

    /// May the robot turn on the spot through `angle` (radians, + counter-clockwise)? Every 5°
    /// of the swept rectangle must keep the footprint's margin from the map's occupied cells, or,
    /// where it is nearer already, come no nearer.
    fn spin_clear(&self, pose: &Pose2, angle: f64, map: &Costmap) -> bool {
        let Some((foot, margin)) = &self.footprint else {
            return true;
        };
        let c = [pose.x, pose.y];
        let now = foot.clearance(map, c, pose.yaw);
        let n = (angle.abs() / 5f64.to_radians()).ceil().max(1.0) as usize;
        (1..=n).all(|i| {
            let d = foot.clearance(map, c, pose.yaw + angle * i as f64 / n as f64);
            d > *margin || d >= now
        })
    }

    /// Body velocity command (m/s, rad/s) to follow `path` from `pose`.
    pub fn command(
        &mut self,
        pose: &Pose2,
        path: &[[f64; 2]],
        map: &Costmap,
        dt: f64,
    ) -> (f64, f64) {
        if path.len() < 2 {
            return self.stop(dt);
        }
        // A planned turn on the spot ahead: follow the path only as far as its point, stop there
        // and make the turn the way the planner found clear.
        if let Some(sp) = self.spins.get(self.spin_next).copied() {
            if let Some((left, last)) = self.spinning {
                let left = left - crate::math::wrap_angle(pose.yaw - last);
                if left.abs() > SPIN_DONE {
                    self.spinning = Some((left, pose.yaw));
                    let l = &self.params.limits;
                    let w = left.signum() * (1.5 * left.abs()).clamp(0.1, l.max_yaw_rate);
                    return self.ramp(0.0, w, dt);
                }
                self.spinning = None;
                self.spin_next += 1;
                self.closest = self.closest.max(sp.index);
                return self.command(pose, path, map, dt);
            }
            let at = path[sp.index.min(path.len() - 1)];
            let passed = self.closest >= sp.index && pose.inverse_transform_point(at)[0] < 0.0;
            if pose.distance_to(at) < SPIN_AT || passed {
                if self.v.abs() > 0.02 {
                    return self.ramp(0.0, 0.0, dt);
                }
                let mut left = crate::math::wrap_angle(sp.yaw - pose.yaw);
                if left * sp.turn < 0.0 && left.abs() > 0.3 {
                    left -= left.signum() * std::f64::consts::TAU;
                }
                self.spinning = Some((left, pose.yaw));
                return self.command(pose, path, map, dt);
            }
        }
        let horizon = self
            .spins
            .get(self.spin_next)
            .map_or(path.len(), |s| (s.index + 1).clamp(2, path.len()));
        let path = &path[..horizon];
        let p = &self.params;
        // Closest point, searched forward from the last one over a window.
        let end = (self.closest + 40).min(path.len());
        let mut best = (f64::INFINITY, self.closest);
        for (k, q) in path.iter().enumerate().take(end).skip(self.closest) {
            let d = pose.distance_to(*q);
            if d < best.0 {
                best = (d, k);
            }
        }
        self.closest = best.1;
        let lookahead = (self.v.abs() * p.lookahead_time).clamp(p.min_lookahead, p.max_lookahead);
        let target = path[self.closest..]
            .iter()
            .find(|q| pose.distance_to(**q) >= lookahead)
            .copied()
            .unwrap_or(path[path.len() - 1]);
        let local = pose.inverse_transform_point(target);
        let alpha = local[1].atan2(local[0]);
        let remaining: f64 =
            pose.distance_to(path[self.closest]) + super::planner::length(&path[self.closest..]);
        let l = &p.limits;
        // A large heading error is turned out on the spot: the short way round if the swept
        // rectangle clears the map, else the long way, else not at all (the pure-pursuit arc
        // instead). The planner's path turns on the spot only where one of the two fits.
        // The turn goes on until the heading error is under the threshold: that much is swept.
        let spin = if alpha.abs() <= p.rotate_threshold {
            None
        } else {
            let long = alpha - alpha.signum() * std::f64::consts::TAU;
            [alpha, long]
                .into_iter()
                .find(|a| self.spin_clear(pose, a - a.signum() * p.rotate_threshold, map))
        };
        if let Some(alpha) = spin {
            let w = alpha.signum() * (1.5 * alpha.abs()).min(l.max_yaw_rate);
            // Stop moving forward first, then turn.
            let w = if self.v.abs() > 0.05 { 0.0 } else { w };
            return self.ramp(0.0, w, dt);
        }
        let d2 = local[0] * local[0] + local[1] * local[1];
        let curvature = 2.0 * local[1] / d2.max(1e-6);
        let mut v = l.max_speed;
        if curvature.abs() > 1e-6 {
            let radius = 1.0 / curvature.abs();
            if radius < p.regulated_radius {
                v *= (radius / p.regulated_radius).max(0.25);
            }
        }
        let clearance = map.distance_at([pose.x, pose.y]);
        if clearance < p.slow_distance {
            v *= (clearance / p.slow_distance).clamp(0.35, 1.0);
        }
        // Brake so as to stop at the end of the path.
        v = v.min(
            (2.0 * l.max_accel * 0.8 * remaining)
                .sqrt()
                .max(p.min_approach_speed),
        );
        if let Some(cap) = self.speed_cap {
            v = v.min(cap.max(0.0));
        }
        let mut w = v * curvature;
        if w.abs() > l.max_yaw_rate {
            v *= l.max_yaw_rate / w.abs();
            w = w.signum() * l.max_yaw_rate;
        }
        self.ramp(v, w, dt)
    }
}
