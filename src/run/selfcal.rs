//! The stereo rectification's self-calibration (`[rectification] self_calibrate`) scored on
//! truth: its estimate of the right camera's rotation against the camera model's true error, 20 s
//! into the run and at its end. Evaluation only.

use crate::perception::rectification::RectificationEstimate;

/// Seconds of driving after which the estimate is first scored.
pub const SETTLE_S: f64 = 20.0;

/// The self-calibration's estimate against the true rotation (roll, pitch, yaw about the right
/// camera's forward, left and up axes, degrees).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CalibrationScore {
    /// The camera model's true rotation of the right camera, degrees.
    pub truth_deg: [f64; 3],
    /// The estimate at the first frame [`SETTLE_S`] or more into the run (None: the run was
    /// shorter, or the self-calibration is off).
    pub settled: Option<RectificationEstimate>,
    /// The estimate after the last frame.
    pub last: Option<RectificationEstimate>,
}

impl CalibrationScore {
    /// A score for a rig whose right camera is truly rotated by `truth_rad` (roll, pitch, yaw).
    pub(super) fn new(truth_rad: [f64; 3]) -> CalibrationScore {
        CalibrationScore {
            truth_deg: truth_rad.map(f64::to_degrees),
            ..Default::default()
        }
    }

    /// One frame's estimate at run time `t`, seconds.
    pub(super) fn frame(&mut self, t: f64, e: &RectificationEstimate) {
        if t >= SETTLE_S && self.settled.is_none() {
            self.settled = Some(*e);
        }
        self.last = Some(*e);
    }

    /// Estimate minus truth, per angle, degrees.
    pub fn residual_deg(&self, e: &RectificationEstimate) -> [f64; 3] {
        let r = e.roll_pitch_yaw_deg();
        [
            r[0] - self.truth_deg[0],
            r[1] - self.truth_deg[1],
            r[2] - self.truth_deg[2],
        ]
    }

    /// The estimate a run is scored on: at [`SETTLE_S`], or at the end of a shorter run.
    pub fn scored(&self) -> Option<&RectificationEstimate> {
        self.settled.as_ref().or(self.last.as_ref())
    }

    /// The largest of the three residuals of [`Self::scored`], degrees.
    pub fn scored_residual_deg(&self) -> Option<f64> {
        let e = self.scored()?;
        Some(
            self.residual_deg(e)
                .iter()
                .fold(0.0f64, |m, r| m.max(r.abs())),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_score_takes_the_estimate_at_twenty_seconds_and_the_last() {
        let mut s = CalibrationScore::new([0.0, 0.5f64.to_radians(), 0.0]);
        let at = |pitch_deg: f64| RectificationEstimate {
            omega: [-pitch_deg.to_radians(), 0.0, 0.0],
            sigma: [0.0; 3],
            applied: [0.0; 3],
            frames: 1,
            inliers: 20,
            band_px: 1.0,
        };
        s.frame(5.0, &at(0.1));
        assert!(s.settled.is_none());
        assert!(
            (s.scored_residual_deg().unwrap() - 0.4).abs() < 1e-9,
            "a short run: its last"
        );
        s.frame(20.0, &at(0.45));
        s.frame(30.0, &at(0.5));
        assert!((s.scored_residual_deg().unwrap() - 0.05).abs() < 1e-9);
        assert!(s.residual_deg(&s.last.unwrap())[1].abs() < 1e-9);
    }
}
