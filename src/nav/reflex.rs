//! The time-to-contact reflex (seed §7): a speed cap in the controller that does not go through
//! the costmap or the planner. Surfaces that the optic flow sees approaching in the robot's swept
//! corridor with a short time to contact set a stop line ahead (on the robot's odometer: the
//! distance it has driven), and the robot brakes to it under Lee's τ-dot strategy: the
//! deceleration fixed when the reflex fires, a = v² / 2g for the gap g to the line, holds τ̇ at
//! −0.5, a constant-deceleration stop at the line. It then holds the robot while the surface is
//! there. A static surface stops approaching once the robot stops, and the flow of a still
//! camera sees nothing of it, so the hold is released only by what it can see: something that
//! moved in the corridor while the robot stood (a mover that came on and left) and has not
//! approached for `release_s`. A hold longer than `patience_s` is the navigator's to report.

/// The reflex's thresholds: the robot file's `[reflex]` as written (every key optional, these
/// defaults for the missing ones; `Robot::load` checks their ranges).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReflexParams {
    /// Whether the reflex acts at all. Off by default: on the shipped worlds with stereo or
    /// DROID in the map it stopped the robot for surfaces that were not there (the floor's and
    /// the start's time to contact, under the chassis' pitch as it accelerates), in six of nine
    /// worlds; a world that needs it (closed_door) turns it on.
    pub enabled: bool,
    /// It fires for a surface whose time to contact with the footprint's front is below this,
    /// seconds. The default, 2 s, is the least that stops the robot from its top speed (1 m/s
    /// at 0.6 m/s², 0.83 s and 0.83 m) with the frame and processing latency (0.2 s) and the
    /// clearance on top; Nav2's approach zone uses 1.2 s for a slowdown, not a stop.
    pub tau_s: f64,
    /// Where to stop short of the surface, metres from the footprint's front.
    pub clearance: f64,
    /// The corridor: the footprint's width plus this on each side, metres.
    pub corridor_margin: f64,
    /// Surfaces lower than this above the floor are not in the corridor (the floor itself is
    /// not), metres.
    pub min_height: f64,
    /// A hold is released this long after the last approach, where the scene moved while the
    /// robot stood, seconds.
    pub release_s: f64,
    /// A hold longer than this makes the navigator report the goal unreachable, seconds.
    pub patience_s: f64,
}

/// Turned by more than this (radians) since the reflex fired, the surface is no longer ahead:
/// the stop line (a distance along the old heading) is dropped.
pub const TURNED_AWAY: f64 = 0.5;

impl Default for ReflexParams {
    fn default() -> Self {
        ReflexParams {
            enabled: false,
            tau_s: 2.0,
            clearance: 0.5,
            corridor_margin: 0.15,
            min_height: 0.1,
            release_s: 1.0,
            patience_s: 10.0,
        }
    }
}

/// A surface the flow saw approaching in the corridor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    /// Odometer reading when its frame was taken, metres.
    pub odometer: f64,
    /// Distance from the footprint's front to the surface, metres (from the time to contact
    /// times the robot's own speed; a surface that itself approaches is placed nearer than it
    /// is, the safe side): straight ahead as the vision places it, along the path once the
    /// navigator has.
    pub ahead: f64,
    /// Its time to contact, seconds: the region's own as the vision measures it, with the
    /// footprint's front (the distance along the path over the speed) once the navigator has
    /// placed a static one.
    pub tau_s: f64,
    /// The robot stood when its frame was taken: the surface itself moves.
    pub moving: bool,
    /// Where the surface is in the world, from the pose estimate when its frame was taken
    /// (for the navigator's test against the path ahead), metres.
    pub at: [f64; 2],
}

/// What the reflex is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReflexState {
    /// Nothing short of contact in the corridor.
    Idle,
    /// Braking to a stop line at this odometer reading, since the given time.
    Braking {
        /// The stop line, odometer metres.
        line: f64,
        /// When it fired, seconds.
        since: f64,
    },
    /// Stopped short of a surface, since the given time.
    Holding {
        /// The stop line, odometer metres.
        line: f64,
        /// When the robot came to rest at it, seconds.
        since: f64,
    },
}

impl ReflexState {
    /// The state's short name, for recordings.
    pub fn name(&self) -> &'static str {
        match self {
            ReflexState::Idle => "idle",
            ReflexState::Braking { .. } => "braking",
            ReflexState::Holding { .. } => "holding",
        }
    }
}

/// The reflex.
#[derive(Debug, Clone)]
pub struct Reflex {
    /// Its thresholds.
    pub params: ReflexParams,
    /// Where it stands.
    pub state: ReflexState,
    /// The deceleration fixed when it fired, m/s².
    decel: f64,
    /// The robot's deceleration limit, m/s².
    max_decel: f64,
    /// When a surface was last seen approaching, and whether something moved while the robot
    /// stood since the hold began.
    last_sighting: f64,
    moved_while_held: bool,
    /// The heading when it fired, radians.
    heading: f64,
    /// The nearest stop line seen, when last seen and on how many frames in a row, awaiting
    /// confirmation.
    candidate: Option<(f64, f64, u32)>,
    /// Times it fired.
    pub fired: u32,
}

/// A sighting is confirmed by another within this long (two camera frames at 10 Hz, with some
/// slack), seconds.
const CONFIRM_WITHIN: f64 = 0.25;

/// Frames in a row that must put a surface at about the same place before the reflex fires.
const CONFIRM_FRAMES: u32 = 3;

/// The robot counts as standing below this speed, m/s.
const STANDING: f64 = 0.03;

impl Reflex {
    /// An idle reflex for a robot that can decelerate at `max_decel`.
    pub fn new(params: ReflexParams, max_decel: f64) -> Reflex {
        Reflex {
            params,
            state: ReflexState::Idle,
            decel: max_decel,
            max_decel,
            last_sighting: f64::NEG_INFINITY,
            moved_while_held: false,
            heading: 0.0,
            candidate: None,
            fired: 0,
        }
    }

    /// Take one frame's sightings (after the frame's latency), at `time` with the robot at
    /// `odometer` going at `speed` on `heading`.
    pub fn observe(
        &mut self,
        time: f64,
        (odometer, speed, heading): (f64, f64, f64),
        sightings: &[Sighting],
    ) {
        if !self.params.enabled {
            return;
        }
        let p = &self.params;
        let near: Vec<&Sighting> = sightings.iter().filter(|s| s.tau_s < p.tau_s).collect();
        if near.is_empty() {
            return;
        }
        self.last_sighting = time;
        if near.iter().any(|s| s.moving) && matches!(self.state, ReflexState::Holding { .. }) {
            self.moved_while_held = true;
        }
        let line = near
            .iter()
            .map(|s| s.odometer + s.ahead - p.clearance)
            .fold(f64::INFINITY, f64::min);
        match self.state {
            ReflexState::Idle => {
                // One frame's sighting is not enough: the next frames must put a surface at
                // about the same place (a single region's τ can be an outlier, and the floor's
                // regions come out near for a frame or two while the chassis pitches).
                let seen = match self.candidate {
                    Some((l, t, n))
                        if time - t <= CONFIRM_WITHIN
                            && (l - line).abs() <= 0.25 + 0.15 * (line - odometer).abs() =>
                    {
                        n + 1
                    }
                    _ => 1,
                };
                let nearest = self.candidate.map_or(line, |c| c.0.min(line));
                if seen < CONFIRM_FRAMES {
                    self.candidate = Some((if seen == 1 { line } else { nearest }, time, seen));
                    return;
                }
                let line = nearest;
                self.candidate = None;
                let gap = (line - odometer).max(1e-3);
                self.decel = (speed * speed / (2.0 * gap)).clamp(0.05, self.max_decel);
                self.state = ReflexState::Braking { line, since: time };
                self.heading = heading;
                self.fired += 1;
            }
            ReflexState::Braking { line: l, since } => {
                self.state = ReflexState::Braking {
                    line: l.min(line),
                    since,
                };
            }
            ReflexState::Holding { line: l, since } => {
                self.state = ReflexState::Holding {
                    line: l.min(line),
                    since,
                };
            }
        }
    }

    /// The forward speed the robot may have now (None: no cap), at `time` with the robot at
    /// `odometer` going at `speed` on `heading`.
    pub fn cap(&mut self, time: f64, (odometer, speed, heading): (f64, f64, f64)) -> Option<f64> {
        let turned = (heading - self.heading + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        if self.state != ReflexState::Idle && turned.abs() > TURNED_AWAY {
            self.state = ReflexState::Idle;
            return None;
        }
        match self.state {
            ReflexState::Idle => None,
            ReflexState::Braking { line, .. } => {
                let gap = line - odometer;
                if gap <= 0.0 || speed.abs() < STANDING && gap < 0.05 {
                    self.state = ReflexState::Holding { line, since: time };
                    self.moved_while_held = false;
                    return Some(0.0);
                }
                Some((2.0 * self.decel * gap).sqrt())
            }
            ReflexState::Holding { .. } => {
                if self.moved_while_held && time - self.last_sighting >= self.params.release_s {
                    self.state = ReflexState::Idle;
                    self.moved_while_held = false;
                    return None;
                }
                Some(0.0)
            }
        }
    }

    /// Since when the reflex has held the robot, if it does.
    pub fn holding_since(&self) -> Option<f64> {
        match self.state {
            ReflexState::Holding { since, .. } => Some(since),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A robot at 1 m/s that sees a wall 2 m ahead (τ 2 − ε s) brakes at a constant deceleration
    /// to stop `clearance` short of it, holds there, and holds on while the wall stays still.
    #[test]
    fn brakes_at_constant_deceleration_to_the_line_and_holds() {
        let on = ReflexParams {
            enabled: true,
            ..ReflexParams::default()
        };
        let mut r = Reflex::new(on, 0.6);
        let (dt, mut v, mut odo, mut t) = (0.05, 1.0f64, 0.0f64, 0.0f64);
        let wall = 1.95;
        let seen = |odo: f64, v: f64| Sighting {
            odometer: odo,
            ahead: wall - odo,
            tau_s: (wall - odo) / v,
            moving: false,
            at: [wall, 0.0],
        };
        r.observe(t, (odo, v, 0.0), &[seen(odo, v)]);
        r.observe(t + 0.1, (odo, v, 0.0), &[seen(odo, v)]);
        assert_eq!(r.fired, 0, "two frames are not enough");
        assert_eq!(r.cap(t, (odo, v, 0.0)), None);
        // A frame that sees nothing in between starts the count again.
        r.observe(t + 0.2, (odo, v, 0.0), &[]);
        r.observe(t + 0.45, (odo, v, 0.0), &[seen(odo, v)]);
        assert_eq!(r.fired, 0, "seen again too late: a new count");
        r.observe(t + 0.55, (odo, v, 0.0), &[seen(odo, v)]);
        r.observe(t + 0.65, (odo, v, 0.0), &[seen(odo, v)]);
        assert_eq!(r.fired, 1, "three frames in a row");
        let mut taus = Vec::new();
        for _ in 0..200 {
            let cap = r.cap(t, (odo, v, 0.0)).expect("capped");
            v = v.min(cap).max(v - 0.6 * dt);
            odo += v * dt;
            t += dt;
            if v > 0.05 {
                taus.push((wall - 0.5 - odo) / v);
            }
        }
        assert!(matches!(r.state, ReflexState::Holding { .. }));
        assert!(
            v == 0.0 && (odo - (wall - 0.5)).abs() < 0.05,
            "stopped at {odo}"
        );
        // τ of the gap falls at about half a second a second (τ̇ = −0.5).
        let rates: Vec<f64> = taus.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
        let mid = rates[rates.len() / 2];
        assert!((mid + 0.5).abs() < 0.1, "τ̇ {mid}");
        assert!(r.holding_since().is_some());
    }

    /// A mover that approaches the standing robot and then leaves releases the hold.
    #[test]
    fn a_mover_that_leaves_releases_the_hold() {
        let on = ReflexParams {
            enabled: true,
            ..ReflexParams::default()
        };
        let mut r = Reflex::new(on, 0.6);
        let s = |ahead: f64, moving| Sighting {
            odometer: 0.0,
            ahead,
            tau_s: 0.5,
            moving,
            at: [ahead, 0.0],
        };
        r.observe(0.0, (0.0, 0.0, 0.0), &[s(0.4, true)]);
        r.observe(0.01, (0.0, 0.0, 0.0), &[s(0.4, true)]);
        r.observe(0.02, (0.0, 0.0, 0.0), &[s(0.4, true)]);
        assert_eq!(r.cap(0.05, (0.0, 0.0, 0.0)), Some(0.0));
        r.observe(0.5, (0.0, 0.0, 0.0), &[s(0.3, true)]);
        assert_eq!(r.cap(1.0, (0.0, 0.0, 0.0)), Some(0.0));
        assert_eq!(r.cap(1.6, (0.0, 0.0, 0.0)), None, "released");
        // Turned away from a surface: the line is dropped.
        r.observe(1.8, (0.0, 0.0, 0.0), &[s(0.3, false)]);
        r.observe(1.9, (0.0, 0.0, 0.0), &[s(0.3, false)]);
        r.observe(2.0, (0.0, 0.0, 0.0), &[s(0.3, false)]);
        assert!(r.cap(2.05, (0.0, 0.0, 0.0)).is_some());
        assert_eq!(r.cap(2.1, (0.0, 0.0, 0.6)), None);
    }
}
