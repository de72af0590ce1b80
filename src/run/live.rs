//! The closed loop one control tick at a time, for a live view (`agv view`): the same [`Loop`]
//! that `agv run` drives, so a run without interaction is the same run, and the few things an
//! operator may do to it while it runs (drop a box in front of the robot, give it a new goal).

use super::{Loop, RunError, RunOptions, RunReport, TrajectoryRow};
use crate::math::Pose2;
use crate::observation::StereoImages;
use crate::robot::Robot;
use crate::sim::Truth;
use crate::stack::{Stack, TickReport};
use crate::world::{BoxKind, Solid, SolidKind, World};

/// A run in progress, stepped by its caller one control tick at a time.
pub struct Live {
    run: Loop<'static>,
    settled: bool,
}

/// Why an operator's action was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

impl Live {
    /// Set a run up as [`super::run`] does (the run's choices over the world's and the robot
    /// file's), keeping each pair's images for display.
    pub fn new(world: &World, robot: &Robot, opts: &RunOptions) -> Result<Live, RunError> {
        let robot = super::resolve_perception(world, robot, opts);
        let mut run = Loop::new(world, robot, opts, None, &|s| Box::new(s))?;
        run.keep_pair = true;
        run.wall = std::time::Instant::now();
        Ok(Live {
            run,
            settled: false,
        })
    }

    /// Physics steps up to and through the next control tick (the sensors, the stack, the
    /// scoring). A run that has settled (reached and held, or truly at rest) goes on if asked:
    /// a new goal starts it again.
    pub fn tick(&mut self) -> Result<(), RunError> {
        loop {
            let going = self.run.step()?;
            if !going && self.run.metrics.settled() {
                self.settled = true;
            }
            if self
                .run
                .sim
                .step_index()
                .is_multiple_of(self.run.control_every)
            {
                return Ok(());
            }
        }
    }

    /// Has the run settled (the truth says reached and held, or at rest) since its start or
    /// its last new goal?
    pub fn settled(&self) -> bool {
        self.settled
    }

    /// Sim time, seconds.
    pub fn time(&self) -> f64 {
        self.run.sim.time()
    }

    /// Control ticks run so far.
    pub fn ticks(&self) -> u64 {
        self.run.sim.step_index() / self.run.control_every
    }

    /// Physics steps a second.
    pub fn step_hz(&self) -> f64 {
        self.run.world.step_hz
    }

    /// The world as it now is (with the boxes dropped into it among the unexpected things).
    pub fn world(&self) -> &World {
        &self.run.world
    }

    /// The robot the run uses (with the run's perception choices).
    pub fn robot(&self) -> &Robot {
        &self.run.robot
    }

    /// The robot's truth now (display and scoring only).
    pub fn truth(&self) -> Truth {
        self.run.sim.truth()
    }

    /// The movers' solids placed where they truly are now.
    pub fn movers(&self) -> Vec<(Solid, Pose2)> {
        self.run
            .sim
            .mover_poses()
            .into_iter()
            .map(|(i, p)| (self.run.sim.things[i].solid.clone(), p))
            .collect()
    }

    /// The last control tick's report from the stack.
    pub fn last(&self) -> Option<&TickReport> {
        self.run.last.as_ref()
    }

    /// The stereo pair taken since the last call, as the stack got it (None if none was).
    pub fn take_pair(&mut self) -> Option<StereoImages> {
        self.run.last_pair.take()
    }

    /// The obstacle layer's occupied cells, as last reported (world x, y).
    pub fn obstacle_cells(&self) -> &[[f64; 2]] {
        &self.run.obstacle_cells
    }

    /// One row per control tick so far.
    pub fn trajectory(&self) -> &[TrajectoryRow] {
        &self.run.trajectory
    }

    /// Collision episodes so far.
    pub fn collisions(&self) -> usize {
        self.run.sim.collisions().len()
    }

    /// The true clearance of the chassis to the nearest thing now, metres.
    pub fn clearance(&self) -> f64 {
        self.run.sim.clearance().0
    }

    /// Wall seconds since the run was set up.
    pub fn wall_s(&self) -> f64 {
        self.run.wall.elapsed().as_secs_f64()
    }

    /// The stack itself (its costmap, covariance), when the loop drives the real one.
    pub fn stack(&mut self) -> Option<&mut Stack> {
        self.run.stack.stack()
    }

    /// Drop a box of `size` (x, y, z extents, metres) standing on the floor at `center`, turned
    /// by `yaw`: the simulator gets it at once, the robot's map never does, so only its cameras
    /// can find it. Refused off the floor, or where it would land on the robot.
    pub fn drop_box(&mut self, center: [f64; 2], size: [f64; 3], yaw: f64) -> Result<(), Refused> {
        if !size.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(Refused(format!(
                "a box needs three positive sizes in metres, got {size:?}"
            )));
        }
        let f = &self.run.world.factory.floor;
        let r = 0.5 * size[0].hypot(size[1]);
        if !(center[0] - r >= f.min[0]
            && center[0] + r <= f.max[0]
            && center[1] - r >= f.min[1]
            && center[1] + r <= f.max[1])
        {
            return Err(Refused(format!(
                "a box at ({:.2}, {:.2}) would not stand on the floor ({:.1}..{:.1} x {:.1}..{:.1} m)",
                center[0], center[1], f.min[0], f.max[0], f.min[1], f.max[1]
            )));
        }
        let pose = self.run.sim.truth().pose;
        let reach = self.run.robot.circumscribed_radius() + r + 0.05;
        if pose.distance_to(center) < reach {
            return Err(Refused(format!(
                "a box at ({:.2}, {:.2}) would land on the robot: drop it at least {:.2} m from the robot's centre",
                center[0], center[1], reach
            )));
        }
        let solid = Solid {
            kind: SolidKind::Box(BoxKind::Crate),
            center: [center[0], center[1], 0.5 * size[2]],
            half: [0.5 * size[0], 0.5 * size[1], 0.5 * size[2]],
            yaw,
            material: "cardboard".into(),
        };
        self.run.sim.add_box(&solid);
        self.run.world.unexpected.push(solid);
        Ok(())
    }

    /// A new goal: the stack is told (an operator's order), and the truth's judgement of
    /// "reached" moves to it. Refused off the floor or inside something the map knows.
    pub fn set_goal(&mut self, goal: [f64; 2]) -> Result<(), Refused> {
        let f = &self.run.world.factory.floor;
        if !(goal[0] > f.min[0] && goal[0] < f.max[0] && goal[1] > f.min[1] && goal[1] < f.max[1]) {
            return Err(Refused(format!(
                "the goal ({:.2}, {:.2}) is off the floor",
                goal[0], goal[1]
            )));
        }
        let stack = self
            .run
            .stack
            .stack()
            .ok_or_else(|| Refused("this run's navigator takes no new goal".into()))?;
        if stack.costmap().static_lethal(goal) {
            return Err(Refused(format!(
                "the goal ({:.2}, {:.2}) is inside or against something on the factory map",
                goal[0], goal[1]
            )));
        }
        stack.set_goal(goal);
        self.run.world.mission.waypoints = vec![goal];
        self.run.metrics.set_goal(goal);
        self.settled = false;
        Ok(())
    }

    /// End the run: the verdict on truth, the figures, the outputs finished, as `agv run` ends.
    pub fn finish(self) -> Result<RunReport, RunError> {
        self.run.finish(None)
    }
}
