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
    /// The in-view pairs with the mover truly moving (at least the yielding's default
    /// `min_speed`, the speed it acts from): what motion
    /// can show (a standing mover is the static obstacle layer's), and of them detected.
    pub moving: [u64; 2],
    /// Of the moving ones, those moving more along the line of sight from the robot than
    /// across it (coming at the robot or going away), and of them detected.
    pub along_sight: [u64; 2],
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

    /// The same over the pairs with the mover truly moving (None: it never moved in view).
    pub fn moving_recall(&self) -> Option<f64> {
        (self.moving[0] > 0).then(|| self.moving[1] as f64 / self.moving[0] as f64)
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
            let hit = objects.iter().any(|o| near(m, o.centroid, then));
            self.detected += hit as u64;
            // The true velocity, from the timetable over the frame.
            let a = m.pose_at(then);
            let b = m.pose_at(time);
            let dt = (time - then).max(1e-6);
            let v = [(b.x - a.x) / dt, (b.y - a.y) / dt];
            if v[0].hypot(v[1]) >= crate::nav::yielding::YieldParams::default().min_speed {
                self.moving[0] += 1;
                self.moving[1] += hit as u64;
                // The line of sight from the robot to the mover.
                let u = [
                    (q.x - robot.x) / range.max(1e-9),
                    (q.y - robot.y) / range.max(1e-9),
                ];
                let radial = v[0] * u[0] + v[1] * u[1];
                let across = v[0] * u[1] - v[1] * u[0];
                if radial.abs() >= across.abs() {
                    self.along_sight[0] += 1;
                    self.along_sight[1] += hit as u64;
                }
            }
            for t in tracks {
                if near(m, [t.x[0], t.x[1]], time) {
                    let e = t.velocity();
                    self.speed_errors.push((e[0] - v[0]).hypot(e[1] - v[1]));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recall_is_split_by_whether_the_mover_moves_and_how() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/worlds/oncoming_traffic.toml");
        let world = crate::world::World::load(std::path::Path::new(path)).expect("world");
        let movers = &world.movers;
        // The trolley sets off at 1 s from (21.5, 4) along y = 4 towards -x at 0.8 m/s: at 3 s
        // it is near x = 19.9, coming head-on at a robot at (14, 4) facing +x.
        let on = |t: f64| {
            let q = movers[0].pose_at(t - 0.1);
            MovingObject {
                centroid: [q.x, q.y],
                radius: 0.5,
                corners: vec![],
            }
        };
        let mut s = DetectionScore::default();
        s.frame(
            &Pose2::new(14.0, 4.0, 0.0),
            movers,
            3.0,
            0.1,
            &[on(3.0)],
            &[],
        );
        s.frame(&Pose2::new(14.0, 4.0, 0.0), movers, 3.1, 0.1, &[], &[]);
        assert_eq!((s.in_view, s.detected), (2, 1));
        assert_eq!((s.moving, s.along_sight), ([2, 1], [2, 1]));
        // Seen from the side (the robot south of it, facing north), it moves across the line
        // of sight.
        s.frame(
            &Pose2::new(19.6, 0.5, 90f64.to_radians()),
            movers,
            3.0,
            0.1,
            &[on(3.0)],
            &[],
        );
        assert_eq!((s.moving, s.along_sight), ([3, 2], [2, 1]));
        // At the end of its path it stands (mode "once"): in view, not moving; an object
        // elsewhere is a false one.
        let end = movers[0].pose_at(1000.0);
        let robot = Pose2::new(end.x - 3.0, end.y, 0.0);
        let elsewhere = MovingObject {
            centroid: [end.x, end.y + 3.0],
            radius: 0.5,
            corners: vec![],
        };
        s.frame(&robot, movers, 1000.0, 0.1, &[elsewhere], &[]);
        assert_eq!((s.in_view, s.detected, s.false_objects), (4, 2, 1));
        assert_eq!((s.moving, s.along_sight), ([3, 2], [2, 1]));
        assert_eq!(s.moving_recall(), Some(2.0 / 3.0));
        assert!((s.recall() - 0.5).abs() < 1e-12);
    }
}
