//! What moves, scored on truth: the stack's moving objects (`perception::motion`) against the
//! movers' true places and velocities. Evaluation only.
//!
//! A mover counts as in view on a frame when its centre is 0.5 to 8 m ahead of the true robot
//! and within 30 degrees of its heading (occlusion is not modelled, so the recall is a lower
//! bound). An object is on a mover when its centroid lies within the mover's half diagonal plus
//! 0.5 m of the mover's centre (the centroid is of the corners seen, on its near faces, at the
//! earlier frame of the pair).

use crate::math::Pose2;
use crate::perception::motion::{MovingObject, ObjectTrack};
use crate::world::Mover;

/// The figures over a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DetectionScore {
    /// Frames the segmentation ran on.
    pub frames: u64,
    /// (frame, mover) pairs with the mover in view.
    pub in_view: u64,
    /// ... of which an object was on the mover.
    pub detected: u64,
    /// Objects on no mover, over all frames.
    pub false_objects: u64,
    /// For each confirmed track on a mover in view: the error of its velocity, m/s.
    pub speed_errors: Vec<f64>,
}

impl DetectionScore {
    /// Share of the in-view (frame, mover) pairs with an object on the mover.
    pub fn recall(&self) -> f64 {
        self.detected as f64 / self.in_view.max(1) as f64
    }

    /// False objects per frame.
    pub fn false_per_frame(&self) -> f64 {
        self.false_objects as f64 / self.frames.max(1) as f64
    }

    /// Median velocity error of the tracks, m/s (None without any).
    pub fn median_speed_error(&self) -> Option<f64> {
        let mut v = self.speed_errors.clone();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    }

    /// Fold in one frame: the true robot pose, the movers and the time, the objects and tracks.
    pub fn frame(
        &mut self,
        robot: &Pose2,
        movers: &[Mover],
        time: f64,
        frame_dt: f64,
        objects: &[MovingObject],
        tracks: &[ObjectTrack],
    ) {
        self.frames += 1;
        // The movers at the earlier frame of the pair (where the centroids are).
        let then = (time - frame_dt).max(0.0);
        let near = |m: &Mover, p: [f64; 2], at: f64| {
            let q = m.pose_at(at);
            let reach = m.solid.half[0].hypot(m.solid.half[1]) + 0.5;
            (p[0] - q.x).hypot(p[1] - q.y) <= reach
        };
        for o in objects {
            if !movers.iter().any(|m| near(m, o.centroid, then)) {
                self.false_objects += 1;
            }
        }
        for m in movers {
            let q = m.pose_at(then);
            let l = robot.inverse_transform_point([q.x, q.y]);
            let range = l[0].hypot(l[1]);
            if l[0] < 0.5 || range > 8.0 || l[1].atan2(l[0]).abs() > 30f64.to_radians() {
                continue;
            }
            self.in_view += 1;
            if objects.iter().any(|o| near(m, o.centroid, then)) {
                self.detected += 1;
            }
            // The true velocity, from the timetable over the frame.
            let a = m.pose_at(then);
            let b = m.pose_at(time);
            let dt = (time - then).max(1e-6);
            let v = [(b.x - a.x) / dt, (b.y - a.y) / dt];
            for t in tracks {
                if near(m, [t.x[0], t.x[1]], time) {
                    let e = t.velocity();
                    self.speed_errors.push((e[0] - v[0]).hypot(e[1] - v[1]));
                }
            }
        }
    }
}
