//! Pose estimation on the stack's side: an extended Kalman filter over (x, y, yaw) that predicts
//! with wheel odometry at every encoder sample and updates with each bar-code bearing at the
//! physics step it was read, so the scanner's sweep during motion is modelled exactly.
//!
//! Inputs are measurements only ([`crate::observation::Observation`]) plus calibration from the robot
//! model; it never sees truth.

use nalgebra::{Matrix3, Vector3};

use crate::math::{Pose2, wrap_angle};
use crate::observation::{BearingReading, OdometrySample};
use crate::robot::RobotModel;
use crate::world::Target;

/// Fraction of a turn the heading may be off by scrub (1 sigma)...
const TURN_SLIP: f64 = 0.1;
/// ... over this much rotation (radians) before the error decorrelates.
const TURN_CORRELATION: f64 = 0.5;

/// Sideways shift of the axle centre per radian turned (1 sigma, metres).
const TURN_SHIFT: f64 = 0.05;

/// Chi-square gate for one bearing (1 degree of freedom, 99.9 %).
const GATE_CHI2: f64 = 10.83;

/// The filter counts itself lost when at least `LOST_GATED` of the last `LOST_WINDOW` bearings
/// of known targets were gated out (about five scanner revolutions): with the pose right, a
/// gate at 99.9 % rejects one in a thousand; after a collision, a slip or a kidnap, nearly all.
const LOST_WINDOW: usize = 40;
const LOST_GATED: usize = 30;

#[derive(Debug, Clone)]
/// The localiser: an EKF over the robot's planar pose (x, y, yaw) in the world frame.
pub struct Ekf {
    /// State mean: x (m), y (m), yaw (rad).
    pub mean: Vector3<f64>,
    /// State covariance (m², m rad, rad²).
    pub cov: Matrix3<f64>,
    targets: Vec<Target>,
    scanner: [f64; 2],
    wheel_radius: f64,
    track: f64,
    rad_per_tick: f64,
    /// Assumed slip, std of the wheel angle per sqrt(radian turned).
    slip_sigma: f64,
    bearing_sigma: f64,
    last_ticks: Option<(i64, i64)>,
    /// False until the first resection: bearings are collected while the robot stands still.
    pub initialised: bool,
    pending: Vec<BearingReading>,
    /// Physics steps of one scanner revolution.
    revolution_steps: u64,
    /// Bearings used in updates so far.
    pub accepted: u64,
    /// Bearings gated out or naming no known target, so far.
    pub rejected: u64,
    /// Whether each of the last bearings of known targets was used (true) or gated (false).
    recent: std::collections::VecDeque<bool>,
    /// Times the filter found itself lost and re-localised from a resection.
    pub relocalisations: u32,
    /// Where the estimate stood when it was found lost, until the resection re-fixes it.
    lost_at: Option<Pose2>,
    /// What happened that a log should say (lost, re-localised), since the last `take_events`.
    events: Vec<String>,
}

impl Ekf {
    /// `step_hz` is the rate at which measurement steps are numbered (the physics rate).
    pub fn new(
        robot: &RobotModel,
        targets: &[Target],
        guess: Pose2,
        guess_sigma: [f64; 2],
        step_hz: f64,
    ) -> Ekf {
        let sp = guess_sigma[0].max(1e-3).powi(2);
        let sy = guess_sigma[1].max(1e-4).powi(2);
        Ekf {
            mean: Vector3::new(guess.x, guess.y, guess.yaw),
            cov: Matrix3::from_diagonal(&Vector3::new(sp, sp, sy)),
            targets: targets.to_vec(),
            scanner: [robot.localiser.position.x, robot.localiser.position.y],
            wheel_radius: robot.wheel_radius(),
            track: robot.track(),
            rad_per_tick: std::f64::consts::TAU / robot.odometry.ticks_per_rev as f64,
            // The filter assumes more slip than the encoder model has: the physics adds its own.
            slip_sigma: (2.0 * robot.odometry.slip_sigma).max(1e-3),
            bearing_sigma: robot.localiser.bearing_sigma.max(1e-5),
            last_ticks: None,
            initialised: false,
            pending: Vec::new(),
            revolution_steps: (step_hz / robot.localiser.rotation_hz).ceil().max(1.0) as u64,
            accepted: 0,
            rejected: 0,
            recent: Default::default(),
            relocalisations: 0,
            lost_at: None,
            events: Vec::new(),
        }
    }

    /// The log lines of what happened since the last call (lost, re-localised).
    pub fn take_events(&mut self) -> Vec<String> {
        std::mem::take(&mut self.events)
    }

    /// Note whether a bearing of a known target was used; found lost, start again from a
    /// resection on the bearings that come next (the robot is stopped while not localised).
    fn note(&mut self, used: bool) {
        self.recent.push_back(used);
        if self.recent.len() > LOST_WINDOW {
            self.recent.pop_front();
        }
        let gated = self.recent.iter().filter(|u| !**u).count();
        if self.recent.len() == LOST_WINDOW && gated >= LOST_GATED {
            self.events.push(format!(
                "localiser lost: {gated} of the last {LOST_WINDOW} bar-code bearings failed the gate at ({:.2}, {:.2}, {:.1} deg); re-localising from the bar-code ids",
                self.mean[0],
                self.mean[1],
                self.mean[2].to_degrees()
            ));
            self.lost_at = Some(self.pose());
            self.relocalisations += 1;
            self.initialised = false;
            self.pending.clear();
            self.recent.clear();
            // The resection starts from the estimate; its spread is what a lost pose may be off.
            let sp = 1.0f64;
            let sy = 10f64.to_radians().powi(2);
            self.cov = Matrix3::from_diagonal(&Vector3::new(sp, sp, sy));
        }
    }

    /// The mean as a pose.
    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.mean[0], self.mean[1], self.mean[2])
    }

    /// The covariance of the position (x, y), square metres.
    pub fn position_covariance(&self) -> [[f64; 2]; 2] {
        [
            [self.cov[(0, 0)], self.cov[(0, 1)]],
            [self.cov[(1, 0)], self.cov[(1, 1)]],
        ]
    }

    /// 1-sigma position (metres, the larger principal axis) and heading (radians) uncertainty.
    pub fn sigmas(&self) -> (f64, f64) {
        let sub = self.cov.fixed_view::<2, 2>(0, 0).into_owned();
        let ev = sub.symmetric_eigenvalues();
        (ev.max().max(0.0).sqrt(), self.cov[(2, 2)].max(0.0).sqrt())
    }

    /// Dead-reckon with one encoder sample.
    pub fn predict(&mut self, s: &OdometrySample) {
        let Some((l0, r0)) = self.last_ticks.replace((s.left_ticks, s.right_ticks)) else {
            return;
        };
        let al = (s.left_ticks - l0) as f64 * self.rad_per_tick;
        let ar = (s.right_ticks - r0) as f64 * self.rad_per_tick;
        let dl = al * self.wheel_radius;
        let dr = ar * self.wheel_radius;
        let ds = 0.5 * (dl + dr);
        let dth = (dr - dl) / self.track;
        let th = self.mean[2] + 0.5 * dth;
        let (s_, c_) = th.sin_cos();
        self.mean[0] += ds * c_;
        self.mean[1] += ds * s_;
        self.mean[2] = wrap_angle(self.mean[2] + dth);
        let f = Matrix3::new(1.0, 0.0, -ds * s_, 0.0, 1.0, ds * c_, 0.0, 0.0, 1.0);
        // Wheel noise: slip random walk plus half a tick of quantisation, in metres.
        let q = self.rad_per_tick * self.wheel_radius;
        let var_l = (self.slip_sigma * self.wheel_radius).powi(2) * al.abs() + q * q / 12.0;
        let var_r = (self.slip_sigma * self.wheel_radius).powi(2) * ar.abs() + q * q / 12.0;
        // d(x, y, yaw) / d(dl, dr)
        let g = nalgebra::Matrix3x2::new(
            0.5 * c_ + ds * s_ / (2.0 * self.track),
            0.5 * c_ - ds * s_ / (2.0 * self.track),
            0.5 * s_ - ds * c_ / (2.0 * self.track),
            0.5 * s_ + ds * c_ / (2.0 * self.track),
            -1.0 / self.track,
            1.0 / self.track,
        );
        let n = nalgebra::Matrix2::new(var_l, 0.0, 0.0, var_r);
        self.cov = f * self.cov * f.transpose() + g * n * g.transpose();
        // Turning scrubs the tyres: the chassis turns a few per cent less or more than the wheel
        // difference says, and the error is correlated over a turn, not white per step.
        self.cov[(2, 2)] += TURN_SLIP * TURN_SLIP * dth.abs() * TURN_CORRELATION;
        // Scrub also shifts the axle centre sideways while turning.
        let shift = TURN_SHIFT * TURN_SHIFT * dth.abs() * TURN_CORRELATION;
        self.cov[(0, 0)] += shift;
        self.cov[(1, 1)] += shift;
    }

    /// Predicted bearing of target `t` from state `x`, and its Jacobian.
    fn observe(&self, x: &Vector3<f64>, t: &Target) -> Option<(f64, nalgebra::RowVector3<f64>)> {
        let (s, c) = x[2].sin_cos();
        let [px, py] = self.scanner;
        let dx = t.position[0] - (x[0] + c * px - s * py);
        let dy = t.position[1] - (x[1] + s * px + c * py);
        let q = dx * dx + dy * dy;
        if q < 1e-6 {
            return None;
        }
        let dsx = -s * px - c * py;
        let dsy = c * px - s * py;
        let h = nalgebra::RowVector3::new(dy / q, -dx / q, (dy * dsx - dx * dsy) / q - 1.0);
        Some((wrap_angle(dy.atan2(dx) - x[2]), h))
    }

    /// Update with one bearing: an iterated EKF step (the measurement is relinearised about the
    /// updated state), which matters while the start guess is still decimetres off. Returns
    /// false if the reading was gated out or names no target.
    pub fn update(&mut self, r: &BearingReading) -> bool {
        if !self.initialised {
            // Lost within this tick: the rest wait for the resection.
            self.pending.push(*r);
            return false;
        }
        let Some(t) = self.targets.iter().find(|t| t.id == r.id).copied() else {
            self.rejected += 1;
            return false;
        };
        let prior = self.mean;
        let r_var = self.bearing_sigma.powi(2);
        let Some((z0, h0)) = self.observe(&prior, &t) else {
            self.rejected += 1;
            return false;
        };
        let s0 = (h0 * self.cov * h0.transpose())[(0, 0)] + r_var;
        let inn0 = wrap_angle(r.bearing - z0);
        if inn0 * inn0 / s0 > GATE_CHI2 {
            self.rejected += 1;
            self.note(false);
            return false;
        }
        self.note(true);
        let mut x = prior;
        let mut k = self.cov * h0.transpose() / s0;
        let mut h = h0;
        for _ in 0..3 {
            let Some((zi, hi)) = self.observe(&x, &t) else {
                break;
            };
            let si = (hi * self.cov * hi.transpose())[(0, 0)] + r_var;
            k = self.cov * hi.transpose() / si;
            h = hi;
            let inn = wrap_angle(r.bearing - zi) - (hi * (prior - x))[(0, 0)];
            x = prior + k * inn;
        }
        self.mean = x;
        self.mean[2] = wrap_angle(self.mean[2]);
        // Joseph form keeps the covariance symmetric and positive.
        let i_kh = Matrix3::identity() - k * h;
        self.cov = i_kh * self.cov * i_kh.transpose() + k * k.transpose() * r_var;
        self.accepted += 1;
        true
    }

    /// Resection from the bearings of at least one full revolution taken at rest: Gauss-Newton
    /// least squares from the operator's guess, the covariance from the information matrix.
    /// An EKF started on a decimetre-off guess linearises badly on its first readings and then
    /// gates out the good ones; a batch solve does not.
    fn resect(&mut self) -> bool {
        let mut ids: Vec<u32> = self.pending.iter().map(|r| r.id).collect();
        ids.sort_unstable();
        ids.dedup();
        let span = match (self.pending.first(), self.pending.last()) {
            (Some(a), Some(b)) => b.step - a.step,
            _ => 0,
        };
        if ids.len() < 3 || span + 1 < self.revolution_steps {
            return false;
        }
        let r_var = self.bearing_sigma.powi(2);
        let mut x = self.mean;
        if self.lost_at.is_some() {
            // Lost: the estimate may be metres off, too far for Gauss-Newton to find its way
            // from. Start from the best place on a grid over the targets' surroundings.
            x = self.global_start().unwrap_or(x);
        }
        let mut info = Matrix3::zeros();
        for _ in 0..15 {
            let mut jtj = Matrix3::zeros();
            let mut jtr = Vector3::zeros();
            for r in &self.pending {
                let Some(t) = self.targets.iter().find(|t| t.id == r.id) else {
                    continue;
                };
                let Some((z, h)) = self.observe(&x, t) else {
                    continue;
                };
                let res = wrap_angle(r.bearing - z);
                jtj += h.transpose() * h;
                jtr += h.transpose() * res;
            }
            let Some(inv) = jtj.try_inverse() else {
                return false;
            };
            let dx = inv * jtr;
            x += dx;
            x[2] = wrap_angle(x[2]);
            info = jtj / r_var;
            if dx.norm() < 1e-9 {
                break;
            }
        }
        // Reject a solution whose residuals are not those of bearing noise (a bad start guess
        // converging to the wrong place): keep collecting instead.
        let mut chi2 = 0.0;
        for r in &self.pending {
            if let Some((z, _)) = self
                .targets
                .iter()
                .find(|t| t.id == r.id)
                .and_then(|t| self.observe(&x, t))
            {
                chi2 += wrap_angle(r.bearing - z).powi(2) / r_var;
            }
        }
        let dof = self.pending.len().saturating_sub(3).max(1) as f64;
        let Some(cov) = info.try_inverse() else {
            return false;
        };
        if chi2 / dof > 4.0 {
            self.pending.drain(..self.pending.len() / 2);
            return false;
        }
        self.mean = x;
        // Twice the information-matrix covariance: readings of one revolution are not quite
        // independent of the small motion while the robot settles.
        self.cov = cov * 2.0;
        self.accepted += self.pending.len() as u64;
        if let Some(was) = self.lost_at.take() {
            let ids: std::collections::BTreeSet<u32> = self.pending.iter().map(|r| r.id).collect();
            self.events.push(format!(
                "re-localised from {} bearings of {} bar-code targets at ({:.3}, {:.3}, {:.2} deg): {:.3} m and {:.2} deg from the lost estimate",
                self.pending.len(),
                ids.len(),
                x[0],
                x[1],
                x[2].to_degrees(),
                (x[0] - was.x).hypot(x[1] - was.y),
                wrap_angle(x[2] - was.yaw).to_degrees()
            ));
        }
        self.pending.clear();
        self.initialised = true;
        true
    }

    /// The best start for a resection found by search: every point of a 0.2 m grid over the
    /// targets' bounding box (2 m beyond it), the heading that best fits the bearings there (the
    /// circular mean of the differences), scored by the summed squared bearing residuals. The
    /// ids make it unambiguous wherever three or more targets are seen at spread bearings.
    fn global_start(&self) -> Option<Vector3<f64>> {
        let seen: Vec<(&BearingReading, [f64; 2])> = self
            .pending
            .iter()
            .filter_map(|r| {
                let t = self.targets.iter().find(|t| t.id == r.id)?;
                Some((r, t.position))
            })
            .collect();
        if seen.is_empty() {
            return None;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for t in &self.targets {
            for k in 0..2 {
                lo[k] = lo[k].min(t.position[k] - 2.0);
                hi[k] = hi[k].max(t.position[k] + 2.0);
            }
        }
        const STEP: f64 = 0.2;
        let nx = ((hi[0] - lo[0]) / STEP).ceil() as usize;
        let ny = ((hi[1] - lo[1]) / STEP).ceil() as usize;
        let mut best: Option<(f64, Vector3<f64>)> = None;
        for j in 0..=ny {
            for i in 0..=nx {
                let p = [lo[0] + i as f64 * STEP, lo[1] + j as f64 * STEP];
                let (mut sx, mut sy) = (0.0, 0.0);
                for (r, t) in &seen {
                    let d = (t[1] - p[1]).atan2(t[0] - p[0]) - r.bearing;
                    sx += d.cos();
                    sy += d.sin();
                }
                let yaw = sy.atan2(sx);
                let x = Vector3::new(p[0], p[1], yaw);
                let cost: f64 = seen
                    .iter()
                    .map(|(r, t)| {
                        let z = (t[1] - p[1]).atan2(t[0] - p[0]) - yaw;
                        wrap_angle(r.bearing - z).powi(2)
                    })
                    .sum();
                if best.is_none_or(|b| cost < b.0) {
                    best = Some((cost, x));
                }
            }
        }
        best.map(|b| b.1)
    }

    /// Fold in one tick of measurements in the order they were taken.
    pub fn process(&mut self, odometry: &[OdometrySample], bearings: &[BearingReading]) {
        if !self.initialised {
            for o in odometry {
                self.predict(o);
            }
            self.pending.extend_from_slice(bearings);
            self.resect();
            return;
        }
        let mut b = 0;
        for o in odometry {
            self.predict(o);
            while b < bearings.len() && bearings[b].step <= o.step {
                self.update(&bearings[b]);
                b += 1;
            }
        }
        for r in &bearings[b..] {
            self.update(r);
        }
        if !self.initialised {
            self.resect();
        }
    }
}
